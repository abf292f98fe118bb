"""Semantic-to-geometric conversion (gate 3): camera model, projection, inflation.

Frames, units and pixel conventions are stated once in `shared.geometry.camera`.
Entry point: `shared.geometry.convert.convert` (and `convert_with_report`), with the
consistency gate and its reasons documented there; the function is deliberately not
re-exported here, where it would shadow its own module. `inflate_polygon` / `erode_polygon` are the sound offsets the reach gate
reuses. Nothing here does I/O except the documented YAML loaders.
"""

from shared.geometry.camera import (
    CalibrationError,
    CameraCalibration,
    CameraModel,
    calibration_from_mapping,
    load_calibration,
)
from shared.geometry.convert import (
    ConversionResult,
    GeometryRejection,
    GeometrySettings,
    MapPrior,
    camera_model,
)
from shared.geometry.corridor import free_space, robot_corridor
from shared.geometry.goal import candidate_path, candidate_paths, goal_from_cue, goal_from_map
from shared.geometry.inflation import (
    InflationSettings,
    delay_radius,
    erode_polygon,
    inflate_polygon,
    inflate_polygons,
    inflation_terms,
    localization_radius,
    motion_radius,
    offset_factor,
    perception_radius,
    transfer_radius,
)
from shared.geometry.polygons import (
    DegeneratePolygon,
    polygon_contract,
    region_contract,
    to_shapely,
)
from shared.geometry.priors import ClassPrior, ClassPriors, PriorsError, load_class_priors
from shared.geometry.projection import (
    ItemRejection,
    ProjectedObstacle,
    ProjectedRegion,
    ProjectionResult,
    ProjectionSettings,
    project_not_floor,
    project_object,
    project_objects,
    project_region,
    project_scene_items,
)
from shared.geometry.reprojection import ReprojectionSettings, floor_jacobian, reprojection_error_m

__all__ = [
    "CalibrationError",
    "CameraCalibration",
    "CameraModel",
    "ClassPrior",
    "ClassPriors",
    "ConversionResult",
    "DegeneratePolygon",
    "GeometryRejection",
    "GeometrySettings",
    "InflationSettings",
    "ItemRejection",
    "MapPrior",
    "PriorsError",
    "ProjectedObstacle",
    "ProjectedRegion",
    "ProjectionResult",
    "ProjectionSettings",
    "ReprojectionSettings",
    "calibration_from_mapping",
    "camera_model",
    "candidate_path",
    "candidate_paths",
    "delay_radius",
    "erode_polygon",
    "floor_jacobian",
    "free_space",
    "goal_from_cue",
    "goal_from_map",
    "inflate_polygon",
    "inflate_polygons",
    "inflation_terms",
    "load_calibration",
    "load_class_priors",
    "localization_radius",
    "motion_radius",
    "offset_factor",
    "perception_radius",
    "polygon_contract",
    "project_not_floor",
    "project_object",
    "project_objects",
    "project_region",
    "project_scene_items",
    "region_contract",
    "reprojection_error_m",
    "robot_corridor",
    "to_shapely",
    "transfer_radius",
]
