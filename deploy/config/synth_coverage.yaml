# A generated sequence that observes about 91 % of the ground-truth room surface (hislam_synth --config;
# the default path looks slightly down and sees hardly any ceiling, 73 %). Used to check the mapper against
# the complete ground-truth mesh, as HI-SLAM evaluates on Replica: two loops on a wider ellipse, the heading
# between inward and along the path, and a pitch swinging +-45 degrees around 10 degrees up four times per
# loop so that floor, walls and ceiling are all seen. Keys not named here keep the defaults of
# deploy/config/synth_default.yaml.
num_frames: 400
path:
  num_loops: 2
  radius_fraction: 0.45
  look_inward: 0.6
  pitch_deg: 10
  pitch_amplitude_deg: 45
  rotation_cycles_per_loop: 4
  yaw_amplitude_deg: 25
