# Neural map (hislam_run --mesh) configuration: pass it with --config (repeatable, later files override).
# Every key is optional; the values below are the built-in defaults (paper Sec. III-C and IV-A).
mapper:
  # Rays (pixels) per iteration, half drawn in proportion to the depth certainty 1/variance (paper: 2048, 0.5).
  rays_per_iteration: 2048
  certainty_fraction: 0.5
  # Online schedule: iterations per new keyframe and after a global update (paper: 10 and 50); extra
  # iterations over all keyframes before meshing (0: online only).
  iterations_per_keyframe: 10
  iterations_after_global_update: 50
  final_iterations: 0
  # Adam learning rates of the hash table and of the SDF / colour MLPs (Co-SLAM's Replica settings).
  hash_grid_learning_rate: 0.01
  network_learning_rate: 0.01
  # Hash encoding (Instant-NGP): 16 levels x 2 features, base resolution 16, finest cell 4 cm, table 2^16
  # rows per level for rooms (the paper uses 2^19 for its apartment).
  hash_levels: 16
  hash_features_per_level: 2
  log2_table_size: 16
  base_resolution: 16
  finest_cell_size_m: 0.04
  # CUDA builds on a CUDA device: the hash-grid encoding, its gradients and the double backward of the
  # normal loss as fused kernels (common/mapping/hash_grid_kernels.cu) instead of about sixty tensor ops
  # over [8, N, L] index and weight tensors. Their CUDA test passed on an H100 (2026-12-22); false runs the
  # tensor code (the CPU path and reference) on the GPU too.
  hash_grid_cuda_kernels: true
  # CUDA builds on a CUDA device: the rest of the field query (positional encoding, both networks, the SDF
  # gradient) and its backward with the normal loss's double backward as fused kernels
  # (common/mapping/field_kernels.cu) instead of some four hundred autograd ops per iteration; false runs
  # the tensor code (the CPU path and reference) on the GPU too.
  field_cuda_kernels: true
  # CUDA builds on a CUDA device: the volume rendering of Eq. (4)-(5) and the losses of Eq. (6)-(10) with
  # their gradients as two fused kernels (common/mapping/rendering_loss_kernels.cu) instead of some two
  # hundred autograd ops per iteration; false runs the tensor code on the GPU too.
  rendering_cuda_kernels: true
  # Truncation tr (band half width of the depth-guided samples, SDF target of free space; paper 10 cm) and
  # the bell width of Eq. (4) (see common/mapping/volume_rendering.h for why it is not tr).
  truncation_m: 0.10
  bell_width_m: 0.01
  # Samples per ray: in the truncation band around the depth, and uniform in [near, far] (paper: 11 + 32).
  # far grows with the deepest keyframe depth.
  band_samples: 11
  uniform_samples: 32
  near_m: 0.1
  far_m: 5.0
  # Loss weights of Eq. (10): colour, depth, normal, SDF, free space (paper: 10, 0.1, 1, 1000, 2).
  colour_weight: 10
  depth_weight: 0.1
  normal_weight: 1
  sdf_weight: 1000
  free_space_weight: 2
  # Depths beyond this are ignored; scene bounds = keyframe depth bounds + margin, grown (with extra room)
  # when the camera explores beyond them.
  max_depth_m: 10
  bounds_margin_m: 0.2
  bounds_growth_m: 1.0
  # Growing keeps everything learned: the hash grid normalises by a cube of at least this side around its
  # first box and keeps it (HashGrid::GrowBox), so its coarse cells are sized for a room. (Rebuilding the
  # field on each grown box, as before, lost the table and owed 50 iterations each time: 790 instead of 540
  # iterations on the demo room.)
  grown_normalization_extent_m: 8.0
  # Mesh: marching cubes voxel (paper evaluation: 2 cm) and culling of faces no keyframe saw.
  voxel_size_m: 0.02
  cull_mesh: true
  # Seed of the ray sampler and of the field's initial weights: on the CPU a given input and seed give the
  # same map every run (CUDA's atomic gradient sums still vary in the last bits).
  seed: 0
  # Monocular input (tracker poses and depths): map units fixed so that the first keyframes' median depth is
  # this many "metres" (the field's metric settings assume a room-sized scene).
  nominal_median_depth_m: 2.0
  # Which tracker depths are mapped (ground-truth depths always are). A depth whose BA variance exceeds
  # max_relative_depth_variance times the keyframe's median variance is dropped (0: keep all), and so is one
  # that fewer than consistency_min_views of the keyframes within consistency_radius (buffer order) confirm to
  # within consistency_max_relative_difference of its depth (common/mapping/depth_consistency.h;
  # consistency_min_views 0: no check). Demo room, 300 frames, tracker input: mesh accuracy 5.60 cm without
  # the check, 3.37 cm with it; precision 81.8 -> 88.6 %; completion ratio of the observed ground truth
  # 66.0 -> 52.8 % (the dropped depths leave holes).
  max_relative_depth_variance: 4.0
  # With depth priors, a depth within prior_agreement (relative) of its JDSA-aligned prior is kept whatever
  # its BA variance (a texture-less pixel the prior placed; 0: no exception).
  prior_agreement: 0.05
  consistency_radius: 2
  consistency_max_relative_difference: 0.1
  consistency_min_views: 1
