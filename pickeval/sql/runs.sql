-- The newest evaluation run, so that a query need not name a split or a model id: installed after
-- views.sql and macros.sql. "Newest" is the run with the latest created_at (then the larger run_id).
-- Each of current_split(), run_model(name) and run_predictions fails with a message, never answers
-- NULL or no rows, when the lake holds no evaluation run yet.

-- One row: the newest run, its split and role, its baseline and how many models it scored.
CREATE OR REPLACE VIEW latest_run AS
WITH newest AS (
    SELECT run_id FROM evaluations ORDER BY created_at DESC, run_id DESC LIMIT 1
)
SELECT
    e.run_id,
    max(e.created_at) AS created_at,
    max(e.split) AS split,
    max(e.role) AS role,
    max(e.baseline_id) AS baseline_id,
    count(DISTINCT e.model_id) AS n_models
FROM evaluations AS e
JOIN newest USING (run_id)
GROUP BY e.run_id;

-- The models of the newest run, one row each.
CREATE OR REPLACE VIEW run_models AS
SELECT DISTINCT e.model_id, e.model_name
FROM evaluations AS e
JOIN latest_run USING (run_id);

-- The split of the newest evaluation run. Example: FROM split_picks(current_split(), 'test').
CREATE OR REPLACE MACRO current_split() AS (
    SELECT CASE
        WHEN count(*) = 0 THEN error('current_split(): the lake holds no evaluation run yet; run '
            || '`pickeval evaluate --lake LAKE --models CKPT` first, or name the split')
        ELSE max(split)
    END
    FROM latest_run
);

-- The model_id of the model of the newest run named `name` (its model_name, or its model_id: 'picker',
-- 'oracle' or a checkpoint hash). Example: FROM acceptance_curve(run_model('shallow')).
CREATE OR REPLACE MACRO run_model(name) AS (
    WITH __pe_args AS (SELECT name::VARCHAR AS __pe_name)
    SELECT CASE
        WHEN count(__pe_r.model_id) = 1 THEN max(__pe_r.model_id)
        WHEN NOT EXISTS (FROM latest_run) THEN error('run_model(): the lake holds no evaluation run yet; run '
            || '`pickeval evaluate --lake LAKE --models CKPT` first')
        WHEN count(__pe_r.model_id) = 0 THEN error('run_model(''' || max(__pe_args.__pe_name)
            || '''): no model of the newest run has this name or id; its models: SELECT * FROM run_models')
        ELSE error('run_model(''' || max(__pe_args.__pe_name) || '''): ' || count(__pe_r.model_id)::VARCHAR
            || ' models of the newest run have this name; give a model_id: SELECT * FROM run_models')
    END
    FROM __pe_args
    LEFT JOIN run_models AS __pe_r
        ON __pe_r.model_name = __pe_args.__pe_name OR __pe_r.model_id = __pe_args.__pe_name
);

-- The newest run's picks (its split and role, usually the test picks) beside the score of each of its
-- models: the rows its metrics were computed from.
CREATE OR REPLACE VIEW run_predictions AS
SELECT p.*
FROM pick_predictions AS p
JOIN splits AS s ON s.pick_id = p.pick_id
JOIN latest_run AS r ON s.split = current_split() AND s.role = r.role
WHERE p.model_id IN (SELECT model_id FROM run_models);
