# Meta-World multi-task scene (wldm/MetaWorldMulti-v0), read by `wldm quickstart`
# and later by training/evaluation configs.
suite: metaworld
max_episode_steps: 1000   # the expert needs 481 steps on average, p95 602, max 834
pixels: false
image_size: 64
camera: wldm_front
demo_frames: 64
