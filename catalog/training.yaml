# Training objects with example grasps (the paper's Section VI-A: six simple shape primitives,
# one example grasp each, 12 contact areas covering edges, corners and curved surfaces).
#
# Why the contacts are where they are:
# - Every grasp is antipodal (the two normals oppose), as a parallel gripper grasps, and both
#   fingers share one pointing direction t, as on a parallel gripper.
# - Corners are box corners touched along the body diagonal; t = (1, -1, 0) is perpendicular to
#   the diagonal and to the projection of one corner edge, so one of the corner's three ridges
#   runs along X^F and the corner looks the same from both fingers (the antipodal corner is the
#   first one mirrored in y, and this corner is symmetric under that mirror).
# - Edges are 90° box edges touched along the bisector of their faces, t along the edge: the
#   area is the ridge z = |x| in the contact frame, identical from both fingers.
# - Curved contacts are on a sphere and a cylinder, normal radial (given explicitly: a
#   tessellated surface's facet normal is off the true normal by up to a few degrees), t along
#   the cylinder's axis so the trough z ≈ x²/2r runs along Y^F.
# Labels are for checking the clustering only; the algorithms never read them.
catalog: training
description: Six simple shape primitives with one antipodal example grasp each (12 contacts).
objects:
  - name: cube
    description: 40 mm cube; corners.
    shape: {type: box, extents: [0.04, 0.04, 0.04]}
    grasps:
      - name: diagonal-corners
        why: Opposite corners along the body diagonal.
        contacts:
          - {point: [0.02, 0.02, 0.02], pointing: [1, -1, 0], label: corner}
          - {point: [-0.02, -0.02, -0.02], pointing: [1, -1, 0], label: corner}
  - name: brick
    description: 60 x 40 x 30 mm cuboid; corners with unequal adjacent faces.
    shape: {type: box, extents: [0.06, 0.04, 0.03]}
    grasps:
      - name: diagonal-corners
        why: Opposite corners; the diagonal of the touching faces' normals is still (1, 1, 1).
        contacts:
          - {point: [0.03, 0.02, 0.015], pointing: [1, -1, 0], label: corner}
          - {point: [-0.03, -0.02, -0.015], pointing: [1, -1, 0], label: corner}
  - name: square-bar
    description: 30 x 30 x 120 mm bar; long 90° edges.
    shape: {type: box, extents: [0.03, 0.03, 0.12]}
    grasps:
      - name: opposite-edges
        why: Two opposite long edges at mid-length, fingers pointing along the edge.
        contacts:
          - {point: [0.015, 0.015, 0.0], pointing: [0, 0, 1], label: edge}
          - {point: [-0.015, -0.015, 0.0], pointing: [0, 0, 1], label: edge}
  - name: plank
    description: 80 x 50 x 25 mm plank; 90° edges between faces of unequal width.
    shape: {type: box, extents: [0.08, 0.05, 0.025]}
    grasps:
      - name: opposite-edges
        why: Two opposite long edges (along x) at mid-length, fingers pointing along the edge.
        contacts:
          - {point: [0.0, 0.025, 0.0125], pointing: [1, 0, 0], label: edge}
          - {point: [0.0, -0.025, -0.0125], pointing: [1, 0, 0], label: edge}
  - name: ball
    description: Sphere of 25 mm radius; doubly curved.
    shape: {type: sphere, radius: 0.025, subdivisions: 5}
    grasps:
      - name: equator
        why: Two antipodal points on the equator.
        contacts:
          - {point: [0.025, 0.0, 0.0], normal: [1, 0, 0], pointing: [0, 0, 1], label: curved}
          - {point: [-0.025, 0.0, 0.0], normal: [-1, 0, 0], pointing: [0, 0, 1], label: curved}
  - name: can
    description: Cylinder of 20 mm radius, 80 mm tall; singly curved.
    shape: {type: cylinder, radius: 0.02, height: 0.08, sections: 128}
    grasps:
      - name: side
        why: Two antipodal points on the side at mid-height, fingers along the axis.
        contacts:
          - {point: [0.02, 0.0, 0.0], normal: [1, 0, 0], pointing: [0, 0, 1], label: curved}
          - {point: [-0.02, 0.0, 0.0], normal: [-1, 0, 0], pointing: [0, 0, 1], label: curved}
