# Every dependency is a Debian 12 package installed by scripts/setup.sh; only find_package here.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d objdetect)
find_package(TBB REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
find_package(Ceres REQUIRED)
# Google Highway (libhwy-dev): portable SIMD with run-time dispatch (include/rgbdslam/core/simd.h). Guarded:
# several modules may ask for it. Debian 12 ships a CMake config (hwy::hwy); pkg-config `libhwy` otherwise.
if(NOT TARGET hwy::hwy)
  find_package(hwy CONFIG QUIET)
  if(NOT TARGET hwy::hwy)
    find_package(PkgConfig REQUIRED)
    pkg_check_modules(RGBDSLAM_HWY REQUIRED IMPORTED_TARGET libhwy)
    add_library(hwy::hwy INTERFACE IMPORTED)
    target_link_libraries(hwy::hwy INTERFACE PkgConfig::RGBDSLAM_HWY)
  endif()
endif()
include(${CMAKE_CURRENT_LIST_DIR}/Robot.cmake)  # optional: ROS bags and node, libfreenect, OpenNI2

# libdeflate (libdeflate-dev): whole-buffer zlib inflate for the PNG reader's common layouts (src/io/png_inflate.h).
if(NOT TARGET PkgConfig::RGBDSLAM_DEFLATE)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(RGBDSLAM_DEFLATE REQUIRED IMPORTED_TARGET libdeflate)
endif()
# libjpeg-turbo's TurboJPEG API (libturbojpeg0-dev): JPEG colour decoded straight to RGB (src/io/jpeg_turbo.h).
if(NOT TARGET PkgConfig::RGBDSLAM_TURBOJPEG)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(RGBDSLAM_TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)
endif()
# ISA-L (libisal-dev, x86-64 and arm64): its inflate decodes the PNG reader's streams ~1.6x faster than libdeflate's
# (docs/mapping.md, fourteenth round). Optional: without it libdeflate inflates (RGBDSLAM_HAVE_ISAL unset).
if(NOT TARGET PkgConfig::RGBDSLAM_ISAL)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(RGBDSLAM_ISAL QUIET IMPORTED_TARGET libisal)
endif()
