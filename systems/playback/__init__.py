"""Playback and pictures of a run.

- :mod:`~fml_drake.systems.playback.replay` — meshcat HTML and rerun ``.rrd`` recordings of
  a run (the arm's meshes, the tool path, the experience, the velocity map); its names are
  exported here.
- :mod:`~fml_drake.systems.playback.figures` — the experiments' and the pour's figures.
- :mod:`~fml_drake.systems.playback.screenshot` — a headless browser's picture of an HTML
  playback, and what is in it.
- :mod:`~fml_drake.systems.playback.viewer` — a live meshcat server, on localhost unless asked.
"""

from fml_drake.systems.playback.replay import (ArmMesh, Playback, arm_chain, arm_meshes, arm_poses, best_view,
    frame_view, legend_html, playback_of, save_meshcat_html, scene_points, tool_axes, tube_mesh,
    velocity_slice_rgb, write_playback, write_rerun_recording)

__all__ = ['ArmMesh', 'Playback', 'arm_chain', 'arm_meshes', 'arm_poses', 'best_view', 'frame_view',
    'legend_html', 'playback_of', 'save_meshcat_html', 'scene_points', 'tool_axes', 'tube_mesh',
    'velocity_slice_rgb', 'write_playback', 'write_rerun_recording']
