# treespec spheres panda: overshoot <= 0.02 m, coverage >= 0.99 (of 10,000 surface samples per link)
bodies:
  panda_link2:  # coverage 0.9944, overshoot 1.90 cm
    link: panda_link2
    spheres:
      - {offset: [0.0032, -0.1354, 0.0101], radius: 0.0708}
      - {offset: [0.0032, -0.0034, 0.0643], radius: 0.0694}
      - {offset: [-0.0033, -0.0621, 0.0209], radius: 0.0706}
      - {offset: [-0.0033, -0.0767, 0.0535], radius: 0.0642}
      - {offset: [0.0032, -0.0034, 0.0318], radius: 0.0659}
      - {offset: [-0.0033, -0.1500, -0.0117], radius: 0.0616}
      - {offset: [-0.0033, -0.1500, 0.0209], radius: 0.0630}
      - {offset: [0.0226, -0.1647, -0.0008], radius: 0.0483}
      - {offset: [-0.0292, -0.1647, -0.0008], radius: 0.0446}
      - {offset: [-0.0098, -0.0034, 0.0318], radius: 0.0641}
      - {offset: [-0.0033, -0.1207, -0.0008], radius: 0.0688}
  panda_link3:  # coverage 0.9928, overshoot 1.88 cm
    link: panda_link3
    spheres:
      - {offset: [0.0245, 0.0135, -0.0588], radius: 0.0738}
      - {offset: [0.0810, 0.0428, -0.0070], radius: 0.0691}
      - {offset: [-0.0094, -0.0061, -0.0796], radius: 0.0597}
      - {offset: [0.0810, 0.0428, 0.0033], radius: 0.0686}
      - {offset: [-0.0207, 0.0233, -0.1003], radius: 0.0397}
      - {offset: [0.0132, -0.0158, -0.0899], radius: 0.0501}
      - {offset: [0.0471, 0.0233, -0.0381], radius: 0.0736}
      - {offset: [-0.0320, -0.0061, -0.1003], radius: 0.0397}
      - {offset: [0.0810, 0.0330, -0.0070], radius: 0.0687}
  panda_link4:  # coverage 0.9935, overshoot 1.90 cm
    link: panda_link4
    spheres:
      - {offset: [-0.0582, 0.0608, 0.0133], radius: 0.0738}
      - {offset: [-0.0016, -0.0025, 0.0426], radius: 0.0693}
      - {offset: [-0.0923, 0.0819, -0.0063], radius: 0.0596}
      - {offset: [-0.0242, 0.0292, 0.0328], radius: 0.0738}
      - {offset: [-0.0923, 0.0924, 0.0230], radius: 0.0485}
      - {offset: [-0.0696, 0.0924, -0.0161], radius: 0.0506}
      - {offset: [-0.0016, 0.0081, 0.0426], radius: 0.0686}
      - {offset: [-0.1036, 0.0924, -0.0063], radius: 0.0504}
      - {offset: [-0.0696, 0.0397, -0.0063], radius: 0.0543}
  panda_link5:  # coverage 0.9991, overshoot 1.89 cm
    link: panda_link5
    spheres:
      - {offset: [0.0033, 0.0102, -0.2087], radius: 0.0696}
      - {offset: [-0.0032, 0.0755, -0.0037], radius: 0.0654}
      - {offset: [-0.0032, 0.0319, -0.1155], radius: 0.0675}
      - {offset: [0.0033, 0.0646, -0.0782], radius: 0.0666}
      - {offset: [0.0033, 0.0428, -0.0410], radius: 0.0656}
      - {offset: [0.0033, 0.0319, -0.1528], radius: 0.0686}
      - {offset: [-0.0032, 0.0537, -0.0037], radius: 0.0648}
      - {offset: [-0.0032, -0.0116, -0.2273], radius: 0.0536}
      - {offset: [-0.0032, 0.0428, -0.1528], radius: 0.0659}
      - {offset: [-0.0162, -0.0007, -0.2273], radius: 0.0544}
      - {offset: [0.0162, -0.0116, -0.2273], radius: 0.0526}
      - {offset: [-0.0032, 0.0211, -0.0782], radius: 0.0553}
      - {offset: [-0.0032, 0.0102, -0.2087], radius: 0.0697}
      - {offset: [0.0033, 0.0755, -0.0037], radius: 0.0655}
      - {offset: [0.0033, 0.0319, -0.1341], radius: 0.0681}
      - {offset: [-0.0032, 0.0646, -0.0782], radius: 0.0666}
      - {offset: [0.0033, 0.0319, -0.0782], radius: 0.0659}
      - {offset: [0.0033, 0.0428, -0.1528], radius: 0.0658}
      - {offset: [-0.0162, -0.0116, -0.2273], radius: 0.0531}
      - {offset: [0.0033, 0.0211, -0.1341], radius: 0.0677}
      - {offset: [-0.0032, 0.0428, -0.0410], radius: 0.0656}
      - {offset: [0.0033, 0.0211, -0.2087], radius: 0.0677}
  panda_link6:  # coverage 0.9912, overshoot 1.90 cm
    link: panda_link6
    spheres:
      - {offset: [0.0050, -0.0044, 0.0150], radius: 0.0591}
      - {offset: [0.0792, -0.0044, 0.0032], radius: 0.0615}
      - {offset: [0.0792, 0.0347, 0.0032], radius: 0.0597}
      - {offset: [0.0898, -0.0123, -0.0027], radius: 0.0579}
      - {offset: [0.0156, 0.0191, 0.0091], radius: 0.0552}
      - {offset: [0.0474, -0.0123, 0.0032], radius: 0.0571}
  panda_link7:  # coverage 0.9991, overshoot 1.90 cm
    link: panda_link7
    spheres:
      - {offset: [-0.0072, -0.0072, 0.0778], radius: 0.0448}
      - {offset: [0.0223, 0.0223, 0.0778], radius: 0.0448}
      - {offset: [0.0076, -0.0146, 0.0778], radius: 0.0448}
      - {offset: [-0.0145, 0.0075, 0.0778], radius: 0.0448}
      - {offset: [0.0518, 0.0444, 0.0843], radius: 0.0335}
      - {offset: [0.0297, 0.0444, 0.0810], radius: 0.0392}
  panda_hand:  # coverage 0.9948, overshoot 1.90 cm
    link: panda_hand
    spheres:
      - {offset: [0.0019, -0.0078, 0.0119], radius: 0.0464}
      - {offset: [-0.0019, -0.0679, 0.0389], radius: 0.0387}
      - {offset: [0.0019, -0.0679, 0.0065], radius: 0.0378}
      - {offset: [-0.0019, 0.0042, 0.0443], radius: 0.0385}
      - {offset: [-0.0019, 0.0523, 0.0119], radius: 0.0421}
      - {offset: [0.0019, 0.0644, 0.0443], radius: 0.0384}
      - {offset: [-0.0056, -0.0439, 0.0443], radius: 0.0349}
      - {offset: [0.0019, 0.0764, 0.0281], radius: 0.0405}
      - {offset: [-0.0093, -0.0920, 0.0011], radius: 0.0234}
      - {offset: [-0.0130, -0.0439, -0.0097], radius: 0.0237}
  panda_leftfinger:  # coverage 0.9960, overshoot 1.89 cm
    link: panda_leftfinger
    spheres:
      - {offset: [0.0006, 0.0145, 0.0175], radius: 0.0225}
      - {offset: [-0.0077, 0.0071, 0.0458], radius: 0.0200}
  panda_rightfinger:  # coverage 0.9974, overshoot 1.90 cm
    link: panda_rightfinger
    spheres:
      - {offset: [-0.0006, -0.0145, 0.0175], radius: 0.0225}
      - {offset: [-0.0067, -0.0107, 0.0447], radius: 0.0211}
