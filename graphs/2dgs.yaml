name: 2dgs
description: The seed's 2DGS pipeline — CAD flanged shaft -> surfels (2DGS disks) fitted to ray-cast renders with the 2DGS depth-distortion and depth-normal losses on the paper's schedule (from 10 % / 23 % of the steps) -> TSDF of the surfels' ray-disk depths (2DGS defaults) and surfel Poisson -> held-out images and mesh metrics against the exact tessellated CAD.
params: {n: 30000, views: 24, size: 128, iterations: 600, test_every: 4, resolution: 256, seed: 0}
nodes:
  cad:      {op: cad.template, params: {template: flanged_shaft}}
  mesh:     {op: cad.tessellate, inputs: {cad: cad}, params: {tolerance: 0.01}}
  samples:  {op: sample.area_weighted, inputs: {mesh: mesh}, params: {n: "${params.n}", seed: "${params.seed}"}}
  init:     {op: gaussians.from_samples, inputs: {samples: samples}, params: {sh_degree: 0}}
  cameras:  {op: cameras.orbit, inputs: {target: mesh}, params: {n_views: "${params.views}", width: "${params.size}", height: "${params.size}"}}
  gt:       {op: render.mesh, inputs: {mesh: mesh, cameras: cameras}, params: {light: fixed}}
  fitted:
    op: fit.gaussians
    inputs: {gaussians: init, cameras: cameras, target: gt, mesh: mesh}
    params: {mode: surfel, iterations: "${params.iterations}", test_every: "${params.test_every}", sh_degree: 0,
             distortion: 100.0, distortion_from: 60, depth_normal: 0.05, depth_normal_from: 140,
             densify_from: 100, densify_every: 100, seed: "${params.seed}"}
  pred:     {op: render.gaussians, inputs: {gaussians: fitted, cameras: cameras}, params: {mode: surfel}}
  images:   {op: evaluate.images, inputs: {pred: pred, target: gt}, params: {mask: true, test_every: "${params.test_every}"}}
  tsdf:     {op: extract.tsdf, inputs: {gaussians: fitted, cameras: cameras}, params: {mode: surfel, resolution: "${params.resolution}"}}
  surfels:  {op: extract.surfels, inputs: {gaussians: fitted, cameras: cameras}, params: {depth: 9}}
  tsdf_clean:    {op: repair.remove_small_components, inputs: {mesh: tsdf}, params: {min_area_fraction: 0.01}}
  surfels_clean: {op: repair.remove_small_components, inputs: {mesh: surfels}, params: {min_area_fraction: 0.01}}
  score_tsdf:    {op: evaluate.mesh, inputs: {pred: tsdf_clean, reference: mesh}}
  score_surfels: {op: evaluate.mesh, inputs: {pred: surfels_clean, reference: mesh}}
  table:
    op: evaluate.mesh_table
    inputs: {m0: score_tsdf, m1: score_surfels}
    params: {labels: [tsdf_surfel_depth, poisson_surfels]}
outputs: [fitted, images, table]
