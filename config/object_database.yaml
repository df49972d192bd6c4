# The m4m object database: what a perception class id means (m4m_ros/object_database.py).
# size: full size along the object's own x, y, z [m] (a cylinder: diameter, diameter, height);
# mass [kg]; friction: lateral Coulomb coefficient; movable: false = an immovable obstacle.
#
# ref200000_obj<N>: object N of reference scene 200000 (the demo's level-2 problem, 10 movables),
# written from m4m_core's copy of the scene with every float in full (repr) precision, so that the
# ingested scene equals the reference scene bit for bit (sizes are 2 x the half extents).
classes:
  ref200000_obj6:
    shape: cylinder
    size: [0.06, 0.06, 0.15]
    mass: 0.02235356150886858
    friction: 0.8037133392150958
    movable: false
  ref200000_obj7:
    shape: cylinder
    size: [0.06, 0.06, 0.18793458398672766]
    mass: 0.31016849150883896
    friction: 1.1939037934203482
    movable: false
  ref200000_obj8:
    shape: box
    size: [0.08269812475527008, 0.15752513416736222, 0.1918909931826296]
    mass: 0.4532431822607923
    friction: 1.0314492133115334
    movable: false
  ref200000_obj9:
    shape: box
    size: [0.06, 0.14313155175095188, 0.18]
    mass: 0.048999560672179365
    friction: 0.8953951072287062
    movable: false
  ref200000_obj10:
    shape: cylinder
    size: [0.06343262009280971, 0.06343262009280971, 0.15]
    mass: 0.2202671321402424
    friction: 1.0251991251103751
    movable: false
  ref200000_obj11:
    shape: box
    size: [0.07831164279668294, 0.06599000741387918, 0.22918382000322796]
    mass: 0.15383257920590093
    friction: 0.8033713841830808
    movable: true
  ref200000_obj12:
    shape: box
    size: [0.06444350467902416, 0.08647203002257539, 0.18]
    mass: 0.23324693522447443
    friction: 0.972098842302215
    movable: true
  ref200000_obj13:
    shape: cylinder
    size: [0.10506083517066003, 0.10506083517066003, 0.15]
    mass: 0.42379043567120045
    friction: 1.156683099101786
    movable: true
  ref200000_obj14:
    shape: cylinder
    size: [0.06, 0.06, 0.17010647952408361]
    mass: 0.374821156121065
    friction: 0.9231822124067136
    movable: true
  ref200000_obj15:
    shape: cylinder
    size: [0.06, 0.06, 0.15]
    mass: 0.11314247221462354
    friction: 1.0807725016135323
    movable: true
  ref200000_obj16:
    shape: box
    size: [0.06, 0.06, 0.2800694701122499]
    mass: 0.3476502322844195
    friction: 0.9944119887956028
    movable: true
  ref200000_obj17:
    shape: cylinder
    size: [0.12262829242465792, 0.12262829242465792, 0.1684678889775229]
    mass: 0.19166962867159099
    friction: 0.808330039425431
    movable: true
  ref200000_obj18:
    shape: cylinder
    size: [0.06, 0.06, 0.15]
    mass: 0.11184439939424773
    friction: 1.1255924506061952
    movable: true
  ref200000_obj19:
    shape: box
    size: [0.06, 0.06, 0.2617305645079088]
    mass: 0.032060285153686474
    friction: 0.909459250529517
    movable: true
  ref200000_obj20:
    shape: cylinder
    size: [0.06, 0.06, 0.15]
    mass: 0.32354376310087485
    friction: 1.1617106551851042
    movable: true
  # Generic YCB-like classes (sizes and masses after the YCB object set, rounded).
  ycb_002_master_chef_can:
    shape: cylinder
    size: [0.102, 0.102, 0.139]
    mass: 0.414
    friction: 0.8
    movable: true
  ycb_003_cracker_box:
    shape: box
    size: [0.06, 0.158, 0.21]
    mass: 0.411
    friction: 0.8
    movable: true
  ycb_004_sugar_box:
    shape: box
    size: [0.038, 0.089, 0.175]
    mass: 0.514
    friction: 0.8
    movable: true
  ycb_005_tomato_soup_can:
    shape: cylinder
    size: [0.066, 0.066, 0.101]
    mass: 0.349
    friction: 0.8
    movable: true
  ycb_006_mustard_bottle:
    shape: box
    size: [0.058, 0.095, 0.19]
    mass: 0.603
    friction: 0.8
    movable: true
  ycb_010_potted_meat_can:
    shape: box
    size: [0.05, 0.097, 0.082]
    mass: 0.37
    friction: 0.8
    movable: true
  ycb_021_bleach_cleanser:
    shape: box
    size: [0.065, 0.098, 0.25]
    mass: 1.131
    friction: 0.8
    movable: false
