#!/usr/bin/python3
"""An independent writer of TUM-layout ROS 1 bags (Debian's python3-rosbag), for checking rgbdslam's bag reader
against a bag it did not write itself: colour as bgr8 on /camera/rgb/image_color, depth as 32FC1 metres (NaN for
no measurement) on /camera/depth/image, camera_info from the folder's camera.yaml on both camera_info topics.

usage: write_tum_bag.py FOLDER OUT.bag [MAX_FRAMES]
The folder needs rgb.txt, depth.txt and camera.yaml; colour and depth are paired as associate.py does
(greedy by smallest stamp difference < 0.02 s)."""
import sys

import numpy as np
import rosbag
import rospy
import yaml
from PIL import Image as PilImage
from sensor_msgs.msg import CameraInfo, Image


def read_list(path):
    entries = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            stamp, name = line.split()[:2]
            entries.append((float(stamp), name))
    return entries


def associate(a, b, max_difference=0.02):
    candidates = sorted((abs(ta - tb), i, j) for i, (ta, _) in enumerate(a) for j, (tb, _) in enumerate(b)
                        if abs(ta - tb) < max_difference)
    used_a, used_b, pairs = set(), set(), []
    for _, i, j in candidates:
        if i in used_a or j in used_b:
            continue
        used_a.add(i)
        used_b.add(j)
        pairs.append((i, j))
    return sorted(pairs)


def main():
    folder, out = sys.argv[1], sys.argv[2]
    max_frames = int(sys.argv[3]) if len(sys.argv) > 3 else 0
    with open(folder + "/camera.yaml") as f:
        cam = yaml.safe_load(f)
    scale = float(cam.get("depth_scale", 5000.0))
    rgb, depth = read_list(folder + "/rgb.txt"), read_list(folder + "/depth.txt")
    pairs = associate(rgb, depth)
    if max_frames > 0:
        pairs = pairs[:max_frames]
    info = CameraInfo()
    info.width, info.height = int(cam["width"]), int(cam["height"])
    info.distortion_model = "plumb_bob"
    info.D = [float(x) for x in cam.get("distortion", [0, 0, 0, 0, 0])]
    fx, fy, cx, cy = (float(cam[k]) for k in ("fx", "fy", "cx", "cy"))
    info.K = [fx, 0, cx, 0, fy, cy, 0, 0, 1]
    info.R = [1, 0, 0, 0, 1, 0, 0, 0, 1]
    info.P = [fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0]
    with rosbag.Bag(out, "w") as bag:
        for seq, (i, j) in enumerate(pairs):
            t_rgb, rgb_name = rgb[i]
            t_depth, depth_name = depth[j]
            colour = np.asarray(PilImage.open(folder + "/" + rgb_name).convert("RGB"))
            raw = np.asarray(PilImage.open(folder + "/" + depth_name), dtype=np.uint16)
            metres = raw.astype(np.float32) / np.float32(scale)
            metres[raw == 0] = np.nan
            stamp_rgb, stamp_depth = rospy.Time.from_sec(t_rgb), rospy.Time.from_sec(t_depth)

            msg = Image()
            msg.header.seq, msg.header.stamp, msg.header.frame_id = seq, stamp_rgb, "openni_rgb_optical_frame"
            msg.height, msg.width = colour.shape[:2]
            msg.encoding, msg.is_bigendian, msg.step = "bgr8", 0, 3 * colour.shape[1]
            msg.data = np.ascontiguousarray(colour[:, :, ::-1]).tobytes()
            bag.write("/camera/rgb/image_color", msg, stamp_rgb)
            info.header = msg.header
            bag.write("/camera/rgb/camera_info", info, stamp_rgb)

            msg = Image()
            msg.header.seq, msg.header.stamp, msg.header.frame_id = seq, stamp_depth, "openni_depth_optical_frame"
            msg.height, msg.width = metres.shape
            msg.encoding, msg.is_bigendian, msg.step = "32FC1", 0, 4 * metres.shape[1]
            msg.data = metres.astype("<f4").tobytes()
            bag.write("/camera/depth/image", msg, stamp_depth)
            info.header = msg.header
            bag.write("/camera/depth/camera_info", info, stamp_depth)
    print("wrote %d frames to %s" % (len(pairs), out))


if __name__ == "__main__":
    main()
