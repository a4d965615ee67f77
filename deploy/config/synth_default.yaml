# Defaults of the synthetic scene generator (hislam_synth, common/synth). Every key is optional: a config file
# overlays only the keys it names onto these built-in defaults, and command-line flags override the file.
# Units are given per key. Conventions: world z up, floor at z = 0, room centred on the origin in x and y;
# camera x right, y down, z forward (OpenCV); poses are world_from_camera (camera-to-world).
# Output: the Replica layout (results/frame%06d.jpg, results/depth%06d.png at 6553.5 units/m, traj.txt),
# groundtruth.txt (TUM), calib.txt (fx fy cx cy), mesh.ply and scene.yaml (these options, effective).
# Kept equal to the built-in defaults by the test SynthOptionsTest.DeployedDefaultConfigEqualsBuiltInDefaults;
# regenerate the body with `hislam_synth --print-config`.
seed: 1  # determines room, objects, textures, path, exposure and noise
num_frames: 300  # frames over all loops; 0 = derived from path.speed_mps
jpeg_quality: 95  # JPEG quality of results/frame%06d.jpg (1-100)
camera:
  width: 640  # image width (pixels)
  height: 480  # image height (pixels)
  hfov_deg: 70  # horizontal field of view (degrees); sets fx = fy if 0
  fx: 0  # focal length x (pixels); 0 = from hfov_deg
  fy: 0  # focal length y (pixels); 0 = from hfov_deg
  cx: 0  # principal point x (pixels, centres at integers); 0 = (width-1)/2
  cy: 0  # principal point y (pixels); 0 = (height-1)/2
scene:
  room_size_min: [5, 4, 2.6]  # smallest room extents x, y, z (m)
  room_size_max: [7, 6, 3]  # largest room extents x, y, z (m)
  num_objects: 8  # boxes, cylinders and spheres (6-64, >= 2 of each kind)
  object_size_min_m: 0.3  # smallest footprint side / diameter (m)
  object_size_max_m: 0.8  # largest footprint side / diameter (m)
  object_height_min_m: 0.3  # smallest box / cylinder height (m)
  object_height_max_m: 1.2  # largest box / cylinder height (m)
  floating_sphere_fraction: 0.3  # share of spheres floating above the floor (0-1)
  path_clearance_m: 0.4  # minimum distance camera path - object (m)
  object_gap_m: 0.1  # minimum gap between objects (m)
  wall_gap_m: 0.05  # minimum gap between objects and walls / ceiling (m)
  max_placement_attempts: 20000  # random placements tried per object
  texel_size_m: 0.005  # texture resolution on surfaces (m per texel)
  textureless_fraction: 0.15  # share of texture-less surfaces (0-1); >= 1 of ceiling/walls and >= 1 object always
  textureless_noise: 1.5  # faint noise amplitude on texture-less surfaces (1/255 units, < 2)
path:
  num_loops: 1  # loops around the room (the end meets the start)
  fps: 30  # frame rate (Hz) for the timestamps
  speed_mps: 0  # camera speed (m/s); 0 = set by num_frames
  radius_fraction: 0.5  # path ellipse semi-axes / room half-extents (0-0.95)
  shape_variation: 0.06  # relative amplitude of random radial harmonics (0-0.3)
  loop_variation_m: 0.1  # offset that differs between loops (m)
  height_m: 1.4  # mean camera height above the floor (m)
  height_variation_m: 0.15  # amplitude of the height oscillation (m)
  look_inward: 0.75  # heading: 1 = towards the room centre, 0 = along the path
  pitch_deg: -12  # mean pitch (degrees), negative looks down
  pitch_amplitude_deg: 5  # pitch oscillation amplitude (degrees)
  roll_amplitude_deg: 3  # roll oscillation amplitude (degrees)
  yaw_amplitude_deg: 8  # extra yaw oscillation amplitude (degrees)
  rotation_cycles_per_loop: 2  # yaw/pitch/roll oscillations per loop (rotation speed); 0 = none
  room_clearance_m: 0.4  # minimum distance path - walls/floor/ceiling (m)
render:
  noise_sigma: 0  # Gaussian pixel noise std-dev (8-bit units); 0 = off
  blur_sigma_px: 0  # Gaussian blur std-dev (pixels); 0 = off
  exposure_amplitude: 0  # relative amplitude of the smooth exposure change (0.2 = +-20%); 0 = off
  exposure_period_s: 4  # period of the exposure change (s)
  brightness: 1  # base gain of every frame
  ambient: 0.35  # ambient light (fraction of the albedo)
  light_intensity: 0.55  # intensity of each of the two point lights
  light_falloff_m: 3  # distance where a light's intensity halves (m)
  mip_mapping: true  # filter textures by the pixel footprint (anti-aliasing)
mesh:
  max_edge_m: 0.1  # longest triangle edge on planar surfaces (m)
  max_surface_error_m: 0.0005  # largest mesh-to-surface distance on curves (m)
  include_hidden_bottoms: false  # also export object bottoms that stand on the floor
