# Intrinsics of Aravis's fake GigE Vision camera (arv-fake-gv-camera-0.8:
# 512x512 Mono8), in the sequence format's camera.yaml: a nominal 60 degree
# horizontal field of view, no distortion, looking straight down (camera x =
# body right, y = body backward, z = body down). For a real camera,
# write this file with `touchdown calib intrinsics` and `calib camera-gpsins`.
width: 512
height: 512
K: [443.40500673763256, 0, 255.5, 0, 443.40500673763256, 255.5, 0, 0, 1]
distortion: [0, 0, 0, 0, 0]
cam_from_body:
  R: [0, 1, 0, -1, 0, 0, 0, 0, 1]
  t: [0, 0, 0]
