"""nemf's Python tools: the blob format, the PyTorch reference, conversion, quantisation, training.

Library modules (import them; none changes ``sys.path`` or imports another module of this package that
imports it back):
    blob            writer and strict reader of the ``.nemf`` weight blob (numpy only)
    reference       PyTorch reference of the NeMF decoder and its post-processing
    encoders        the authors' local / global encoders in PyTorch and their blob programs
    convert         authors' checkpoints -> ``.nemf``
    quantize        storage precisions of an f32 blob (round to nearest, or through calibrate)
    calibrate       calibrated int8 / int16 integers (GPTQ, bias correction)
    fixed           the FXPT section and the integer-only reference evaluator
    motion          BVH and motion preparation (numpy, float64), twin of tools/motion
    latent          PyTorch reference of the latent optimisation
    train           training of a generative model on CMU clips
    soft_dtw        PyTorch reference of soft-DTW and its divergence (golden of include/nemf/soft_dtw.hpp)
    renavigate      PyTorch reference of the re-navigating energy (include/nemf/renavigate.hpp), timed solves
    fit             single-motion NeMF fitting: one clip as f(t), written as a single-motion blob
    direct          the in-betweening encoders (LENM / GENM): z in one pass from a window's observed frames

Commands, run from the repository root as ``PYTHONPATH=tools/python /usr/bin/python3 -m nemf_tools.NAME``
(or ``-m nemf_tools NAME``): blob, convert, quantize, calibrate, fixed, motion, latent, train, golden,
encoder_golden, export_onnx, plot, summary, rotation_errors, blob_to_c, strip, soft_dtw, renavigate, fit, direct. ``--help`` on each.
Shared flag meanings: ``--precision`` is always the storage precision of weight matrices
(f32, f16, bf16, int16, int8); ``-o/--output`` a file written; ``--out-dir`` / ``--out`` a folder written.
"""
