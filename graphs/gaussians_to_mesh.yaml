name: gaussians_to_mesh
description: CAD flanged shaft -> Gaussians fitted to ray-cast renders -> every mesh extractor (TSDF, Poisson from depth, Poisson from centres, surfels, opacity level set, ball pivoting) -> repair -> one metrics row per method against the exact tessellated CAD.
params: {n: 30000, views: 24, size: 192, iterations: 300, resolution: 256, metric_samples: 200000, seed: 0}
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
    params: {iterations: "${params.iterations}", sh_degree: 0, mesh_attraction: 2.0, densify: false, seed: "${params.seed}"}
  tsdf:        {op: extract.tsdf, inputs: {gaussians: fitted, cameras: cameras}, params: {resolution: "${params.resolution}"}}
  poisson:     {op: extract.poisson, inputs: {gaussians: fitted, cameras: cameras}, params: {depth: 9}}
  centers:     {op: extract.poisson, inputs: {gaussians: fitted, cameras: cameras}, params: {source: centers, depth: 9}}
  surfels:     {op: extract.surfels, inputs: {gaussians: fitted, cameras: cameras}, params: {depth: 9}}
  levelset:    {op: extract.opacity_levelset, inputs: {gaussians: fitted}, params: {resolution: 192}}
  pivoting:    {op: extract.ball_pivoting, inputs: {gaussians: fitted}}
  tsdf_clean:     {op: repair.remove_small_components, inputs: {mesh: tsdf}, params: {min_area_fraction: 0.01}}
  tsdf_closed:    {op: repair.watertight, inputs: {mesh: tsdf_clean}}
  poisson_clean:  {op: repair.remove_small_components, inputs: {mesh: poisson}, params: {min_area_fraction: 0.01}}
  centers_clean:  {op: repair.remove_small_components, inputs: {mesh: centers}, params: {min_area_fraction: 0.01}}
  surfels_clean:  {op: repair.remove_small_components, inputs: {mesh: surfels}, params: {min_area_fraction: 0.01}}
  pivoting_clean: {op: repair.remove_non_manifold, inputs: {mesh: pivoting}}
  score_tsdf:     {op: evaluate.mesh, inputs: {pred: tsdf_closed, reference: mesh}, params: {n_samples: "${params.metric_samples}"}}
  score_poisson:  {op: evaluate.mesh, inputs: {pred: poisson_clean, reference: mesh}, params: {n_samples: "${params.metric_samples}"}}
  score_centers:  {op: evaluate.mesh, inputs: {pred: centers_clean, reference: mesh}, params: {n_samples: "${params.metric_samples}"}}
  score_surfels:  {op: evaluate.mesh, inputs: {pred: surfels_clean, reference: mesh}, params: {n_samples: "${params.metric_samples}"}}
  score_levelset: {op: evaluate.mesh, inputs: {pred: levelset, reference: mesh}, params: {n_samples: "${params.metric_samples}"}}
  score_pivoting: {op: evaluate.mesh, inputs: {pred: pivoting_clean, reference: mesh}, params: {n_samples: "${params.metric_samples}"}}
  table:
    op: evaluate.mesh_table
    inputs: {m0: score_tsdf, m1: score_poisson, m2: score_centers, m3: score_surfels, m4: score_levelset, m5: score_pivoting}
    params: {labels: [tsdf+watertight, poisson_depth, poisson_centers, surfels, opacity_levelset, ball_pivoting]}
outputs: [tsdf_closed, table]
