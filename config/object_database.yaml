# The m4m object database: what a perception class id means (m4m_ros/object_database.py).
# size: full size along the object's own x, y, z [m] (a cylinder: diameter, diameter, height);
# mass [kg]; friction: lateral Coulomb coefficient; movable: false = an immovable obstacle.
#
# ref200001_obj<N>: object N of reference scene 200001 (the demo's level-2 problem, 10 movables),
# written from m4m_core's copy of the scene with every float in full (repr) precision, so that the
# ingested scene equals the reference scene bit for bit (sizes are 2 x the half extents).
classes:
  ref200001_obj6:
    shape: cylinder
    size: [0.11340901941588152, 0.11340901941588152, 0.18019581357476566]
    mass: 0.25521370473479643
    friction: 0.9618046754539039
    movable: false
  ref200001_obj7:
    shape: cylinder
    size: [0.13976344077864272, 0.13976344077864272, 0.15]
    mass: 0.4496037266676366
    friction: 1.1070327733446261
    movable: false
  ref200001_obj8:
    shape: box
    size: [0.06, 0.076582566808235, 0.19863306185449942]
    mass: 0.06283214654362773
    friction: 0.9784928557247251
    movable: false
  ref200001_obj9:
    shape: cylinder
    size: [0.12171322862095375, 0.12171322862095375, 0.18210109215651787]
    mass: 0.13851756242599228
    friction: 0.8490979108735084
    movable: false
  ref200001_obj10:
    shape: box
    size: [0.06, 0.06145951019700919, 0.2621625043036596]
    mass: 0.3493625628658711
    friction: 0.8727128035411876
    movable: false
  ref200001_obj11:
    shape: box
    size: [0.07834806641195265, 0.06, 0.18]
    mass: 0.34423108775492645
    friction: 1.0778803194001703
    movable: true
  ref200001_obj12:
    shape: cylinder
    size: [0.06, 0.06, 0.18746619539960663]
    mass: 0.14019829371618708
    friction: 1.1418351475583495
    movable: true
  ref200001_obj13:
    shape: box
    size: [0.06, 0.1193899113425653, 0.18]
    mass: 0.192513949243921
    friction: 0.915014508918827
    movable: true
  ref200001_obj14:
    shape: cylinder
    size: [0.06, 0.06, 0.15]
    mass: 0.006610864501821023
    friction: 1.0347180714563349
    movable: true
  ref200001_obj15:
    shape: box
    size: [0.08490572069253156, 0.08558935193415797, 0.18]
    mass: 0.4428538885812232
    friction: 1.1457533270653117
    movable: true
  ref200001_obj16:
    shape: cylinder
    size: [0.06, 0.06, 0.15]
    mass: 0.46577873449814317
    friction: 1.1694959830790372
    movable: true
  ref200001_obj17:
    shape: cylinder
    size: [0.06, 0.06, 0.15]
    mass: 0.2821942877015046
    friction: 1.0471940288048853
    movable: true
  ref200001_obj18:
    shape: box
    size: [0.06599237016103196, 0.07228978300727006, 0.18]
    mass: 0.26856000385865736
    friction: 1.0768003002119233
    movable: true
  ref200001_obj19:
    shape: cylinder
    size: [0.06, 0.06, 0.15]
    mass: 0.05082199002634791
    friction: 1.162518623655396
    movable: true
  ref200001_obj20:
    shape: cylinder
    size: [0.06, 0.06, 0.172970089768544]
    mass: 0.3815233766844582
    friction: 1.0554362563696336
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
