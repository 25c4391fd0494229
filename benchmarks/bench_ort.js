// ONNX Runtime peer of benchmarks/run: the decoder graph exported by nemf_tools.export_onnx, run by
// onnxruntime-node (CPU, one intra-op and one inter-op thread, all graph optimisations); batch 1 (one
// run per frame) and batch 128 (one run over 128 t of one clip). One JSON record per line on stdout.
//   node benchmarks/bench_ort.js --ort DIR --onnx FILE --name NAME [--smoke] [--runs N]
// DIR is the folder that holds node_modules/onnxruntime-node (benchmarks/run installs it there).
'use strict';
const path = require('path');

function arg(name, fallback) {
  const i = process.argv.indexOf(name);
  return i >= 0 && i + 1 < process.argv.length ? process.argv[i + 1] : fallback;
}

async function main() {
  const smoke = process.argv.includes('--smoke');
  const dir = arg('--ort', null), file = arg('--onnx', null), name = arg('--name', 'model');
  const runs = parseInt(arg('--runs', smoke ? '3' : '15'), 10);
  const bytes = parseFloat(arg('--bytes', '0')), flops = parseFloat(arg('--flops', '0'));
  const ort = require(path.join(path.resolve(dir), 'node_modules', 'onnxruntime-node'));
  const session = await ort.InferenceSession.create(file, {
    executionProviders: ['cpu'], intraOpNumThreads: 1, interOpNumThreads: 1, executionMode: 'sequential',
    graphOptimizationLevel: 'all',
  });
  const inputs = session.inputNames;
  // Latent sizes from the graph's input metadata when available, else from the command line.
  const zl = parseInt(arg('--zl', '0'), 10), zg = parseInt(arg('--zg', '0'), 10);
  const feeds = (t) => {
    const f = {t: new ort.Tensor('float32', t, [1, t.length, 1])};
    if (inputs.includes('z_l')) f.z_l = new ort.Tensor('float32', Float32Array.from({length: zl}, (_, i) => Math.sin(i * 0.37)), [1, zl]);
    if (inputs.includes('z_g')) f.z_g = new ort.Tensor('float32', Float32Array.from({length: zg}, (_, i) => Math.cos(i * 0.21)), [1, zg]);
    return f;
  };
  const batch = 128, frames1 = smoke ? 4 : 32;
  const tAll = Float32Array.from({length: batch}, (_, i) => i / 128 * 2 - 1);
  for (const bsz of [1, batch]) {
    const frames = bsz === 1 ? frames1 : batch;
    const calls = bsz === 1 ? Array.from({length: frames}, (_, i) => feeds(tAll.slice(i, i + 1))) : [feeds(tAll)];
    const body = async () => { for (const f of calls) await session.run(f); };
    await body();
    const per = [];
    for (let r = 0; r < runs; ++r) {
      const t0 = process.hrtime.bigint();
      await body();
      per.push(Number(process.hrtime.bigint() - t0) / 1e6 / frames);
    }
    per.sort((a, b) => a - b);
    const median = per.length % 2 ? per[(per.length - 1) / 2] : 0.5 * (per[per.length / 2 - 1] + per[per.length / 2]);
    const rec = {runtime: 'onnxruntime', model: name, precision: 'f32', what: 'heads', batch: bsz, threads: 1,
                 ms_per_frame_median: median, ms_per_frame_min: per[0], ms_per_frame_max: per[per.length - 1], runs,
                 bytes_per_frame: bytes / bsz, flops_per_frame: flops,
                 version: require(path.join(path.resolve(dir), 'node_modules', 'onnxruntime-node', 'package.json')).version};
    console.log(JSON.stringify(rec));
    console.error(`onnxruntime ${name}: batch ${bsz} ${median.toFixed(4)} ms/frame`);
  }
}

main().catch((e) => { console.error('onnxruntime peer failed: ' + (e && e.message ? e.message : e)); process.exit(1); });
