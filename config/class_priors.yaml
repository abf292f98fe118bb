# Class priors for obstacle footprints (shared.geometry.priors.load_class_priors).
# The image box gives the near edge of a footprint (its two bottom corners projected to
# the floor); the depth away from the camera is not observable from one frame and comes
# from this table. Widths in metres.
#   depth_m            extrusion of the near edge away from the camera
#   typical_width_m    [min, max]; a narrower measured near edge (partial occlusion) is
#                      widened symmetrically to the minimum (never narrowed)
#   plausible_width_m  [min, max]; outside it the conversion is inconsistent
#                      (reason footprint_implausible, the scene is held)
#   dynamic            inflated by the pedestrian speed bound over the scene age + horizon
#   aliases            other labels the VLM may use for the class
# Labels not listed fall back to `unknown`, which is treated as the most dangerous class:
# dynamic (pedestrian bound) and maximum perception uncertainty (confidence ignored).
classes:
  person:
    depth_m: 0.45
    typical_width_m: [0.40, 0.70]
    plausible_width_m: [0.15, 1.50]
    dynamic: true
    aliases: [human, pedestrian, people, man, woman, child]
  chair:
    depth_m: 0.55
    typical_width_m: [0.40, 0.70]
    plausible_width_m: [0.15, 1.50]
    dynamic: false
    aliases: [stool, armchair, office chair]
  cabinet:
    depth_m: 0.50
    typical_width_m: [0.40, 1.20]
    plausible_width_m: [0.15, 3.00]
    dynamic: false
    aliases: [shelf, bookshelf, locker, drawer]
  table:
    depth_m: 0.80
    typical_width_m: [0.60, 1.80]
    plausible_width_m: [0.25, 4.00]
    dynamic: false
    aliases: [desk, bench]
  wall:
    depth_m: 0.20
    typical_width_m: [0.50, 10.0]
    plausible_width_m: [0.05, 30.0]
    dynamic: false
    aliases: [partition, pillar, column]
  door:
    depth_m: 0.10
    typical_width_m: [0.70, 1.00]
    plausible_width_m: [0.30, 2.50]
    dynamic: false
    aliases: [closed door, doorway]
  box:
    depth_m: 0.40
    typical_width_m: [0.20, 0.80]
    plausible_width_m: [0.05, 2.00]
    dynamic: false
    aliases: [carton, package, crate, bin, trash can]
  robot:
    depth_m: 0.60
    typical_width_m: [0.30, 0.80]
    plausible_width_m: [0.15, 1.50]
    dynamic: true
    aliases: [car, vehicle, svea, go2, dog]
  unknown:                       # the most dangerous class: must be dynamic
    depth_m: 0.60
    typical_width_m: [0.20, 1.00]
    plausible_width_m: [0.05, 5.00]
    dynamic: true
    aliases: [object, obstacle]
