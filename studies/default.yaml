# The default study: the source paper's population (adults), walking and running, McKibben limits
# of the 20 mm catalogue muscle (25 % contraction, 4 % stretch, 6 bar), and modest assistance
# torques during the phases where the biological joint moment peaks in walking.
format: exodesign-study/1
name: default
description: >
  Attachment points of all six muscles (origin, via points, insertion; along the segment and
  perpendicular) within ±4 cm of the paper preset; rest lengths and each wearer's tendons sized
  by the LP (tendons set standing, with one standing length change per muscle); minimise the
  peak muscle velocity in walking and in running and the total muscle volume.
population:
  name: default            # 53 walking adults (WBDS + Lencioni), 45 runners (Fukuchi)
  adults_only: true
gaits:
  walking: {}
  running: {}
design_space:
  base: paper
  variables:
    - muscles: all
      points: [origin, insertion, via]
      coordinates: [along, offset]
      delta_m: [-0.04, 0.04]
  symmetry: none
  min_abs_offset_m: 0.02
  tendon: standing
  rest_length_m: [0.05, 0.60]
  tendon_length_m: [0.05, 0.40]   # two end fittings (docs/optimize.md, Tendons)
  sizes: {all: [20mm]}
limits:
  min_moment_arm_m: 0.002
requirements:   # assistance, N·m per kg of body mass, over the phase window (% of the cycle)
  - {action: ankle_plantar_flexion, gait: walking, phase_percent: [40, 60], torque_nm_per_kg: 0.10}
  - {action: hip_flexion, gait: walking, phase_percent: [55, 75], torque_nm_per_kg: 0.05}
  - {action: knee_extension, gait: walking, phase_percent: [0, 15], torque_nm_per_kg: 0.05}
objectives: [walking_velocity, running_velocity, volume]
optimizer:
  algorithm: nsga2
  population_size: 100
  trials: 5000
  seed: 1
  polish: recommended     # scipy COBYLA on the knee-point design after the search
margins:        # sized this far inside the McKibben limits [percentage points]; torque requirements × 1.25
  contraction_points: 3.0
  stretch_points: 2.5
  torque_safety_factor: 1.25
robustness:     # every wearer keeps every limit in >= 95 % of 64 scrambled-Sobol fit draws
  draws: 64
  attachment_mm: 10       # each attachment point off by up to ±10 mm along and across its segment
  attachment_mode: per_point
  pelvic_tilt_deg: 3
  segment_scale_sd: 0.03  # thigh and shank length SD around 0.245 H / 0.246 H (WBDS measured leg lengths)
  tendon: refit           # tendons set standing on the wearer as fitted
  share: 0.95
holdout:        # 20 % of each dataset's wearers, stratified by height, never seen by the search
  share: 0.2
