name: "tum_fr1"
width: 640
height: 480
fx: 517.306408
fy: 516.469215
cx: 318.643040
cy: 255.313989
distortion: [0.262383, -0.953104, -0.005358, 0.002628, 1.163314]
depth_scale: 5000
depth_invalid: [0]
colour_registered: true
