# Flight log (cuv_hil.log.log_params.LogParams)
flush_period_s: 1.0        # s of the injected clock between chunk flushes; issue 7: a SIGKILL loses at most ~1 s
chunk_size_bytes: 1048576  # bytes; mcap's default chunk size (1 MiB); the 250 Hz mix fills ~0.3 MiB per second
segment_compression: auto  # each process's segment while it flies (the finished log is zstd): auto = none in lockstep (zstd was a third of the log's instructions a tick), zstd in real time
