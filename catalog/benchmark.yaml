# Novel test objects for grasp planning (the paper's Section VI-B used 8 printed objects).
# None of them is in the training catalog. All are built in code (trimesh primitives, manifold3d
# booleans), so the product needs no mesh files; every object fits a parallel gripper of about
# 10 cm opening across at least one pair of opposite faces or points.
catalog: benchmark
description: Ten procedural novel objects (prisms, booleans, curved solids), 3-8 cm across.
objects:
  - name: hex-prism
    description: Hexagonal prism; 120° edges and flat faces.
    shape: {type: prism, radius: 0.025, height: 0.08, sides: 6}
  - name: tri-prism
    description: Triangular prism; sharp 60° edges opposite flat faces.
    shape: {type: prism, radius: 0.028, height: 0.07, sides: 3}
  - name: tube
    description: Thick-walled tube (cylinder minus cylinder); convex outside, hollow inside.
    shape:
      type: difference
      parts:
        - {type: cylinder, radius: 0.03, height: 0.08}
        - {type: cylinder, radius: 0.022, height: 0.1}
  - name: l-bracket
    description: L-shaped bracket (union of two boxes); convex and concave 90° edges.
    shape:
      type: union
      parts:
        - {type: box, extents: [0.07, 0.02, 0.04], translate: [0.0, -0.025, 0.0]}
        - {type: box, extents: [0.02, 0.07, 0.04], translate: [-0.025, 0.0, 0.0]}
  - name: capsule
    description: Capsule; cylinder with hemispherical ends.
    shape: {type: capsule, radius: 0.02, height: 0.06}
  - name: cone
    description: Cone; an apex, a circular rim edge and a doubly sloped side.
    shape: {type: cone, radius: 0.035, height: 0.07}
  - name: ring
    description: Torus; saddle and convex regions.
    shape: {type: torus, major_radius: 0.03, minor_radius: 0.012}
  - name: drilled-block
    description: Block with a cross hole (box minus cylinder).
    shape:
      type: difference
      parts:
        - {type: box, extents: [0.06, 0.04, 0.04]}
        - {type: cylinder, radius: 0.01, height: 0.08, rotate: {axis: [0, 1, 0], degrees: 90}}
  - name: stepped-shaft
    description: Two coaxial cylinders of different radii (union); a shoulder edge.
    shape:
      type: union
      parts:
        - {type: cylinder, radius: 0.025, height: 0.04, translate: [0.0, 0.0, -0.02]}
        - {type: cylinder, radius: 0.015, height: 0.05, translate: [0.0, 0.0, 0.024]}
  - name: egg
    description: Ellipsoid of radii 40, 25, 20 mm; curvature varying over the surface.
    shape: {type: ellipsoid, radii: [0.04, 0.025, 0.02], subdivisions: 5}
