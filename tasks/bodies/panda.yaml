# treespec spheres panda: overshoot <= 0.02 m, coverage >= 0.99 (of 10,000 surface samples per link)
bodies:
  panda_link2:  # coverage 0.9924, overshoot 1.89 cm
    link: panda_link2
    spheres:
      - {offset: [-0.0004, -0.1398, 0.0000], radius: 0.0732}
      - {offset: [0.0001, -0.0065, 0.0621], radius: 0.0726}
      - {offset: [0.0004, -0.0640, 0.0337], radius: 0.0736}
      - {offset: [-0.0014, -0.0039, 0.0347], radius: 0.0690}
      - {offset: [-0.0010, -0.1394, 0.0181], radius: 0.0728}
      - {offset: [-0.0012, -0.0601, 0.0238], radius: 0.0728}
      - {offset: [0.0226, -0.1647, -0.0117], radius: 0.0483}
      - {offset: [-0.0228, -0.1647, -0.0117], radius: 0.0483}
  panda_link3:  # coverage 0.9944, overshoot 1.90 cm
    link: panda_link3
    spheres:
      - {offset: [0.0776, 0.0432, -0.0035], radius: 0.0720}
      - {offset: [0.0232, 0.0135, -0.0599], radius: 0.0744}
      - {offset: [-0.0092, -0.0045, -0.0798], radius: 0.0602}
      - {offset: [0.0553, 0.0299, -0.0241], radius: 0.0745}
      - {offset: [0.0066, -0.0237, -0.0921], radius: 0.0478}
      - {offset: [-0.0207, 0.0233, -0.1003], radius: 0.0397}
      - {offset: [0.0810, 0.0330, 0.0033], radius: 0.0667}
  panda_link4:  # coverage 0.9980, overshoot 1.90 cm
    link: panda_link4
    spheres:
      - {offset: [-0.0053, 0.0054, 0.0420], radius: 0.0732}
      - {offset: [-0.0648, 0.0690, 0.0107], radius: 0.0738}
      - {offset: [-0.0356, 0.0397, 0.0230], radius: 0.0737}
      - {offset: [-0.0971, 0.0885, -0.0109], radius: 0.0539}
      - {offset: [-0.0953, 0.0894, 0.0131], radius: 0.0536}
      - {offset: [-0.0696, 0.1029, -0.0259], radius: 0.0401}
      - {offset: [-0.0016, -0.0025, 0.0426], radius: 0.0693}
  panda_link5:  # coverage 0.9961, overshoot 1.90 cm
    link: panda_link5
    spheres:
      - {offset: [0.0019, 0.0059, -0.2088], radius: 0.0709}
      - {offset: [-0.0000, 0.0411, -0.1019], radius: 0.0705}
      - {offset: [0.0002, 0.0259, -0.1548], radius: 0.0716}
      - {offset: [-0.0007, 0.0515, -0.0478], radius: 0.0686}
      - {offset: [0.0033, 0.0755, -0.0037], radius: 0.0655}
      - {offset: [-0.0062, -0.0127, -0.2233], radius: 0.0575}
      - {offset: [-0.0011, 0.0451, -0.1625], radius: 0.0650}
      - {offset: [-0.0097, 0.0646, -0.0782], radius: 0.0609}
      - {offset: [0.0033, 0.0537, -0.0037], radius: 0.0648}
      - {offset: [-0.0226, 0.0102, -0.2273], radius: 0.0507}
      - {offset: [0.0162, -0.0116, -0.2273], radius: 0.0526}
  panda_link6:  # coverage 0.9926, overshoot 1.89 cm
    link: panda_link6
    spheres:
      - {offset: [0.0050, 0.0034, 0.0150], radius: 0.0592}
      - {offset: [0.0771, 0.0262, 0.0021], radius: 0.0611}
      - {offset: [0.0794, -0.0086, 0.0010], radius: 0.0616}
      - {offset: [0.0405, 0.0089, 0.0109], radius: 0.0625}
      - {offset: [0.0898, -0.0124, 0.0002], radius: 0.0578}
      - {offset: [0.0048, -0.0099, 0.0126], radius: 0.0568}
      - {offset: [0.0368, -0.0123, 0.0091], radius: 0.0568}
  panda_link7:  # coverage 0.9960, overshoot 1.89 cm
    link: panda_link7
    spheres:
      - {offset: [-0.0060, -0.0042, 0.0790], radius: 0.0460}
      - {offset: [0.0263, 0.0257, 0.0786], radius: 0.0455}
      - {offset: [0.0444, 0.0517, 0.0843], radius: 0.0334}
      - {offset: [0.0100, -0.0160, 0.0768], radius: 0.0438}
      - {offset: [-0.0145, 0.0075, 0.0778], radius: 0.0448}
      - {offset: [0.0444, 0.0296, 0.0810], radius: 0.0391}
  panda_hand:  # coverage 0.9910, overshoot 1.89 cm
    link: panda_hand
    spheres:
      - {offset: [0.0002, -0.0004, 0.0144], radius: 0.0474}
      - {offset: [0.0002, 0.0612, 0.0265], radius: 0.0435}
      - {offset: [-0.0003, -0.0696, 0.0383], radius: 0.0402}
      - {offset: [-0.0009, -0.0670, 0.0061], radius: 0.0387}
      - {offset: [0.0003, -0.0072, 0.0393], radius: 0.0412}
      - {offset: [0.0014, 0.0675, 0.0457], radius: 0.0385}
      - {offset: [0.0002, 0.0278, 0.0246], radius: 0.0449}
      - {offset: [0.0002, -0.0307, 0.0235], radius: 0.0452}
      - {offset: [-0.0019, 0.0644, 0.0119], radius: 0.0403}
  panda_leftfinger:  # coverage 0.9970, overshoot 1.89 cm
    link: panda_leftfinger
    spheres:
      - {offset: [-0.0006, 0.0145, 0.0175], radius: 0.0225}
      - {offset: [-0.0077, 0.0071, 0.0458], radius: 0.0200}
  panda_rightfinger:  # coverage 0.9966, overshoot 1.86 cm
    link: panda_rightfinger
    spheres:
      - {offset: [-0.0006, -0.0145, 0.0175], radius: 0.0225}
      - {offset: [-0.0067, -0.0107, 0.0447], radius: 0.0211}
