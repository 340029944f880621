name: sdf_images
description: Posed photos (NeRF-synthetic folder, alpha = mask) -> fit.sdf (NeuS SDF on the CPU) -> extract.marching_cubes.
params: {path: tests/data/captures/bracket64/nerf, steps: 3000, resolution: 256, seed: 0}
nodes:
  photos:   {op: images.load, params: {path: "${params.path}", split: train}}
  sdf:      {op: fit.sdf, inputs: {target: photos}, params: {steps: "${params.steps}", volume_resolution: "${params.resolution}", seed: "${params.seed}"}}
  surface:  {op: extract.marching_cubes, inputs: {volume: sdf}, params: {keep_components: 1}}
outputs: [surface]
