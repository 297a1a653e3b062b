# A Panda on a table (panda_link0 3 mm inside it, allowed by the ACM), a cup, and a box held in its hand
# (benchmarks/grasped_table.py, tests/test_attached.py).
robot_state:
  attached_collision_objects:
    - link_name: panda_hand
      touch_links: [panda_leftfinger, panda_rightfinger]
      object:
        id: box
        header: {frame_id: panda_hand}
        primitives: [{type: box, dimensions: [0.04, 0.04, 0.08]}]
        primitive_poses: [{position: [0, 0, 0.12], orientation: [0, 0, 0, 1]}]
allowed_collision_matrix:
  entry_names: [panda_link0, table]
  entry_values: [[false, true], [true, false]]
world:
  collision_objects:
    - id: table
      header: {frame_id: world}
      primitives: [{type: box, dimensions: [1.5, 1.6, 0.1]}]
      primitive_poses: [{position: [0.25, 0, -0.047], orientation: [0, 0, 0, 1]}]
    - id: cup
      header: {frame_id: world}
      primitives: [{type: sphere, dimensions: [0.035]}]
      primitive_poses: [{position: [0.431, 0.066, 0.283], orientation: [0, 0, 0, 1]}]
