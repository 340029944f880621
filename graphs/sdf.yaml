name: sdf
description: CAD part -> ray-cast renders (128², 24 views) -> fit.sdf (NeuS SDF, hash grid, occupancy sampling, on the CPU) -> extract.marching_cubes -> metrics against the tessellated CAD.
params: {template: flanged_shaft, views: 24, size: 128, steps: 3000, resolution: 256, seed: 0}
nodes:
  cad:      {op: cad.template, params: {template: "${params.template}"}}
  mesh:     {op: cad.tessellate, inputs: {cad: cad}, params: {tolerance: 0.01}}
  cameras:  {op: cameras.orbit, inputs: {target: mesh}, params: {n_views: "${params.views}", width: "${params.size}", height: "${params.size}"}}
  gt:       {op: render.mesh, inputs: {mesh: mesh, cameras: cameras}, params: {light: fixed}}
  sdf:      {op: fit.sdf, inputs: {target: gt, cameras: cameras}, params: {steps: "${params.steps}", volume_resolution: "${params.resolution}", seed: "${params.seed}"}}
  surface:  {op: extract.marching_cubes, inputs: {volume: sdf}, params: {keep_components: 1}}
  score:    {op: evaluate.mesh, inputs: {pred: surface, reference: mesh}}
outputs: [surface, score]
