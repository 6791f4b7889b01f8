# @package _global_
# What `dvc repro` runs on a 2-core CPU, sized for the whole table in about 45 minutes
# (install included; README "Status"): 35 training segments (7 of them validation) and
# 16 test routes x 2 speeds per terrain, every fifth
# LiDAR frame (2 Hz, 0.3-0.45 m apart at 0.6-0.9 m/s), ResNet-18 and a budget of 500
# optimiser steps per variant.
experiment_name: default
routes:
  # validation held out in space as the test is: a strip 15 % of the map wide (12 m) along
  # the west edge, behind its own 4 m guard band (README, "Validation strip")
  regions: {val_fraction: 0.15}
  # trained at the speeds it is tested at: TC rises with speed on the same ground, and
  # the network does not know the speed; without the slow 0.3 m/s drives the same
  # simulation time drives 35 segments instead of 24 (README, "Training speeds")
  training: {count: 35, length_min_m: 8.0, length_max_m: 15.0, speeds_mps: [0.6, 0.9]}
  # two test speeds, not three: a 0.3 m/s drive costs as much simulation, odometry and
  # evaluation as 0.6 and 0.9 together; that time trains the networks instead.
  # 16 routes, not 8: the paired bootstrap resamples whole routes, and the spread of the
  # validation segments' (constant - model) MAE (sd 0.046) gives a 95 % half-width of
  # 0.023 on 16 routes and 0.016 on 32 (README, "Test routes")
  test: {count: 16, length_min_m: 6.0, length_max_m: 10.0, speeds_mps: [0.6, 0.9]}
dataset:
  lidar_stride: 5
datamodule:
  # every third val frame (0.9-1.35 m apart): the val MAE of each trained variant's
  # checkpoint moved by < 0.001 against all frames (README, "Training"), and each of the
  # 10 checks per variant costs a third (~6 s instead of 18 s)
  val_frame_stride: 3
train:
  # optimiser steps per variant (batch 4: ~1.4 epochs of ~1,700 training frames), peak lr
  # 1.5e-4. Chosen on the validation routes of this experiment (README, "Training"): at
  # 3e-4 the no_color variant collapsed to the constant on this machine's data (val MAE
  # flat at the constant's 0.1635 from step 180, with or without gradient clipping at 1.0)
  # while the full model reached 0.118; at 1.5e-4 no_color learns (best 0.137, final 0.139)
  # and the full model reaches 0.120 (final 0.121), inside its check-to-check scatter. Earlier
  # data: full 0.138 at 1e-4 (flat from step 150), collapsed to the constant at 1e-3. 500
  # steps: the largest budget whose fresh-clone run fits 45 minutes with a margin (600 took
  # about 50 minutes here, 400 took 39:40; each 100 steps of the three variants ~2.7
  # minutes). On this experiment's validation strip (constant 0.1746) the best val MAE at
  # 400 / 600 steps was full 0.1207 / 0.1230 and no_image_encoder 0.1190 / 0.1194 (flat),
  # but no_color 0.1472 / 0.1388: it still learns past 400 (README, "Training").
  max_steps: 500
  val_every_n_steps: 50       # 10 validation checks
  # Images are not noised here (the paper experiment keeps 0.5): a noised image must be
  # re-encoded by the frozen DINOv2 (the cache holds clean embeddings), which cost 4.6 of
  # the full model's 10.5 training minutes; on the validation strip the full model's best
  # MAE was 0.1139 without against 0.1134 with (final 0.1139 / 0.1137), same seed and
  # data (README, "Training")
  augment:
    image_noise_prob: 0.0
  optimizer:
    lr: 1.5e-4
