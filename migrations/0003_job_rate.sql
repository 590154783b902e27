-- The throughput a job reports beside its progress (md.run: simulated ns per day), in a unit the
-- kind names. Written with the progress while the job runs, kept when it ends; NULL for kinds
-- that report none.
ALTER TABLE jobs ADD COLUMN rate REAL;
ALTER TABLE jobs ADD COLUMN rate_unit TEXT;
