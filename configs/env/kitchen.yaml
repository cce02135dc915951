# Franka Kitchen multi-task env (wldm/KitchenMulti-v0): four of the seven tasks in canonical order.
suite: kitchen
max_episode_steps: 500    # the scripted expert needs 378 steps on average, p95 428, max 469 (FrankaKitchen-v1 gives 280)
pixels: false
image_size: 64
camera: null              # the env's default view
demo_frames: 64
