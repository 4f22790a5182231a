-- Off-policy estimates (`pickeval policy-eval`): each model as the picker, estimated from the
-- exploration log. Installed after views.sql. Runs span cells, so the partition columns of their files
-- (cell_id '_all', date = the day of the run) are left out; created_at says when.
CREATE OR REPLACE VIEW policy_evaluations AS
SELECT * EXCLUDE (cell_id, date)
FROM policy_evaluations_all;

-- One row: the newest policy-eval run (the latest created_at, then the larger run_id), what it read
-- (its source set and the logging policies) and its rule.
CREATE OR REPLACE VIEW latest_policy_run AS
WITH newest AS (
    SELECT run_id FROM policy_evaluations ORDER BY created_at DESC, run_id DESC LIMIT 1
)
SELECT
    e.run_id,
    max(e.created_at) AS created_at,
    max(e.rule) AS rule,
    max(e.threshold) AS threshold,
    max(e.logging_policies) AS logging_policies,
    max(e.source_set) AS source_set,
    max(e.n_sources) AS n_sources,
    count(DISTINCT e.model_id) FILTER (WHERE e.role = 'target') AS n_targets
FROM policy_evaluations AS e
JOIN newest USING (run_id)
GROUP BY e.run_id;

-- Every estimate of the newest run as a person reads it: `shown` holds the number and its interval
-- only where the interval says something; a rate the log cannot support reads 'too few to tell' or
-- 'not estimated', with the reason beside it. The logging policy's own rates have role 'logging'.
CREATE OR REPLACE VIEW policy_estimates AS
SELECT
    e.model_name,
    e.role,
    e.rate,
    e.estimator,
    e.status,
    CASE
        WHEN e.status = 'ok' THEN printf('%.4f [%.4f, %.4f]', e.estimate, e.low, e.high)
        WHEN e.status = 'too_few' THEN 'too few to tell'
        ELSE 'not estimated'
    END AS shown,
    e.truth,
    e.effective_sample_size,
    e.matches,
    e.n_scenes,
    e.accepted_share,
    e.reason,
    e.model_id,
    e.run_id
FROM policy_evaluations AS e
JOIN latest_policy_run USING (run_id);

-- Each target's estimate of each rate, by each estimator, beside the logging policy's observed rate
-- in the newest run. Example: SELECT * FROM policy_vs_logging WHERE estimator = 'dr' AND rate = 'mispick'.
CREATE OR REPLACE VIEW policy_vs_logging AS
SELECT
    t.model_name,
    t.rate,
    t.estimator,
    t.shown AS estimate,
    t.truth,
    g.shown AS logged,
    t.effective_sample_size,
    t.matches,
    t.reason
FROM policy_estimates AS t
JOIN policy_estimates AS g ON g.role = 'logging' AND g.rate = t.rate
WHERE t.role = 'target'
ORDER BY t.model_name, t.rate, t.estimator;
