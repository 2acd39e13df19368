"""The worker process: the task queue consumer, the job ledger, the live-stream engine and the
single writer of pipeline results. The only process that loads torch."""
