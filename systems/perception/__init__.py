"""Perceive: RGB-D cameras in the scene and the occupancy they see on the learner's grid.

- :mod:`~fml_drake.systems.perception.cameras` — cameras as Drake ``CameraConfig`` s, added as
  ``RgbdSensor`` s rendering with VTK on the EGL backend (headless), the default pair of the
  shipped table scenes.
- :mod:`~fml_drake.systems.perception.occupancy` — depth and label images to a bool occupancy
  mask (point cloud, self and known-scene filter by render label, voxels, support fill,
  dilation), as functions and as the ``PerceivedOccupancy`` system.
- :mod:`~fml_drake.systems.perception.diagram` — a scene, its cameras and the perceived
  occupancy in one Diagram (what the tests and the benchmark look through; not imported here:
  it builds scenes, and the scenario's schema imports the cameras).

The station perceives its late obstacles with these (:mod:`fml_drake.systems.station.diagram`,
docs/perception.md). Its names are exported here.
"""

from fml_drake.systems.perception.cameras import (DEFAULT_CAMERA_TARGET, CameraRig, add_cameras,
    add_render_engine, check_camera_config, default_camera_configs, look_at, perception_mesh_of,
    use_perception_meshes)
from fml_drake.systems.perception.occupancy import (NO_OCCUPANCY, OccupancyErrors, OccupancyParams,
    PerceivedMap, PerceivedOccupancy, add_perceived_occupancy, ball_offsets, cells_mask, cloud_points,
    compare_occupancy, depth_image_to_points, dilate_cells, fill_down, occupancy_from_views, scene_labels,
    select_points, voxel_cells)

__all__ = ['DEFAULT_CAMERA_TARGET', 'CameraRig', 'add_cameras', 'add_render_engine', 'check_camera_config',
    'default_camera_configs', 'look_at', 'perception_mesh_of', 'use_perception_meshes', 'NO_OCCUPANCY', 'OccupancyErrors', 'OccupancyParams', 'PerceivedMap',
    'PerceivedOccupancy', 'add_perceived_occupancy', 'ball_offsets', 'cells_mask', 'cloud_points',
    'compare_occupancy', 'depth_image_to_points', 'dilate_cells', 'fill_down', 'occupancy_from_views',
    'scene_labels', 'select_points', 'voxel_cells']
