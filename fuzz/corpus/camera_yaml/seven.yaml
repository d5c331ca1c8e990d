width: 640
height: 480
fx: 585
fy: 585
cx: 320
cy: 240
depth_scale: 1000
depth_invalid: [0, 65535]
colour_registered: false
