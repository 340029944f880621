name: extract_table
description: "All seven Gaussians→mesh extractors (TSDF, screened Poisson from depth, surfels, opacity level set, ball pivoting, Delaunay + opacity field, DMTet) on the same fitted Gaussians of one CAD part; one metrics row per method in both Chamfer conventions (sample-to-sample and point-to-surface). benchmarks/extract_methods.py runs it per part (-m params.part=block_with_hole,flanged_shaft,torus_ring) and writes benchmarks/results/extract.md."
params: {part: flanged_shaft, n: 30000, views: 24, size: 128, iterations: 300, seed: 0, metric_samples: 200000}
nodes:
  cad:      {op: cad.template, params: {template: "${params.part}"}}
  mesh:     {op: cad.tessellate, inputs: {cad: cad}}
  samples:  {op: sample.poisson_disk, inputs: {mesh: mesh}, params: {n: "${params.n}", seed: "${params.seed}"}}
  init:     {op: gaussians.from_samples, inputs: {samples: samples}, params: {sh_degree: 0}}
  cameras:  {op: cameras.orbit, inputs: {target: mesh}, params: {n_views: "${params.views}", width: "${params.size}", height: "${params.size}"}}
  gt:       {op: render.mesh, inputs: {mesh: mesh, cameras: cameras}, params: {light: fixed}}
  fitted:
    op: fit.gaussians
    inputs: {gaussians: init, cameras: cameras, target: gt, mesh: mesh}
    params: {iterations: "${params.iterations}", sh_degree: 0, mesh_attraction: 2.0, densify: false, seed: "${params.seed}"}
  tsdf:     {op: extract.tsdf, inputs: {gaussians: fitted, cameras: cameras}}
  poisson:  {op: extract.poisson, inputs: {gaussians: fitted, cameras: cameras}, params: {depth: 9}}
  surfels:  {op: extract.surfels, inputs: {gaussians: fitted, cameras: cameras}, params: {depth: 9}}
  levelset: {op: extract.opacity_levelset, inputs: {gaussians: fitted}, params: {resolution: 192}}
  pivoting: {op: extract.ball_pivoting, inputs: {gaussians: fitted}}
  delaunay: {op: extract.delaunay, inputs: {gaussians: fitted, cameras: cameras}}
  dmtet:    {op: extract.dmtet, inputs: {gaussians: fitted, cameras: cameras}, params: {iterations: 60}}
  s_tsdf:     {op: evaluate.mesh, inputs: {pred: tsdf, reference: mesh}, params: {n_samples: "${params.metric_samples}"}}
  s_poisson:  {op: evaluate.mesh, inputs: {pred: poisson, reference: mesh}, params: {n_samples: "${params.metric_samples}"}}
  s_surfels:  {op: evaluate.mesh, inputs: {pred: surfels, reference: mesh}, params: {n_samples: "${params.metric_samples}"}}
  s_levelset: {op: evaluate.mesh, inputs: {pred: levelset, reference: mesh}, params: {n_samples: "${params.metric_samples}"}}
  s_pivoting: {op: evaluate.mesh, inputs: {pred: pivoting, reference: mesh}, params: {n_samples: "${params.metric_samples}"}}
  s_delaunay: {op: evaluate.mesh, inputs: {pred: delaunay, reference: mesh}, params: {n_samples: "${params.metric_samples}"}}
  s_dmtet:    {op: evaluate.mesh, inputs: {pred: dmtet, reference: mesh}, params: {n_samples: "${params.metric_samples}"}}
  table:
    op: evaluate.mesh_table
    inputs: {m0: s_tsdf, m1: s_poisson, m2: s_surfels, m3: s_levelset, m4: s_pivoting, m5: s_delaunay, m6: s_dmtet}
    params: {labels: [tsdf, poisson, surfels, opacity_levelset, ball_pivoting, delaunay, dmtet]}
outputs: [table]
hydra:
  sweeper:
    params:
      params.part: block_with_hole,flanged_shaft,torus_ring
