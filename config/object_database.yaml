# The m4m object database: what a perception class id means (m4m_ros/object_database.py).
# size: full size along the object's own x, y, z [m] (a cylinder: diameter, diameter, height);
# mass [kg]; friction: lateral Coulomb coefficient; movable: false = an immovable obstacle.
#
# ref100013_obj<N>: object N of reference scene 100013 (the demo's level-1 problem, 5 movables),
# written from m4m_core's copy of the scene with every float in full (repr) precision, so that the
# ingested scene equals the reference scene bit for bit (sizes are 2 x the half extents).
classes:
  ref100013_obj6:
    shape: cylinder
    size: [0.09202683838852219, 0.09202683838852219, 0.15]
    mass: 0.37251409731830926
    friction: 1.0670271566565788
    movable: false
  ref100013_obj7:
    shape: cylinder
    size: [0.06, 0.06, 0.15]
    mass: 0.430962529749706
    friction: 1.0684550429163253
    movable: false
  ref100013_obj8:
    shape: box
    size: [0.08189154983932545, 0.06266113615658479, 0.2431206416260414]
    mass: 0.06036303637523954
    friction: 1.0172270224427962
    movable: false
  ref100013_obj9:
    shape: cylinder
    size: [0.11910298632469082, 0.11910298632469082, 0.15]
    mass: 0.14818136742689808
    friction: 1.1770816735917131
    movable: false
  ref100013_obj10:
    shape: box
    size: [0.07027234552954693, 0.06, 0.23163673220950268]
    mass: 0.025708003399586177
    friction: 1.0715976119929167
    movable: false
  ref100013_obj11:
    shape: cylinder
    size: [0.06, 0.06, 0.15]
    mass: 0.011910085340229581
    friction: 1.048317489193993
    movable: true
  ref100013_obj12:
    shape: cylinder
    size: [0.06, 0.06, 0.15]
    mass: 0.4802343166818782
    friction: 1.0369978047056083
    movable: true
  ref100013_obj13:
    shape: cylinder
    size: [0.06336208639294319, 0.06336208639294319, 0.15]
    mass: 0.18971960854335812
    friction: 1.1810719761608162
    movable: true
  ref100013_obj14:
    shape: box
    size: [0.14723734383735515, 0.10838567291714479, 0.18]
    mass: 0.22141805423267552
    friction: 0.9179245138885832
    movable: true
  ref100013_obj15:
    shape: cylinder
    size: [0.06, 0.06, 0.16731612869396825]
    mass: 0.19535444002868008
    friction: 1.1605276571669363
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
