-- Views that join the lake's tables for analysts. Installed by pickeval.sql.install_views after the
-- base views (scenes, segments, candidates, picks, features_all, crops_all) exist.

-- Expert features of the newest feature set present for each pick.
CREATE OR REPLACE VIEW features AS
SELECT *
FROM features_all
QUALIFY row_number() OVER (PARTITION BY pick_id ORDER BY feature_set_version DESC) = 1;

-- Crop rows without their blobs: which picks have crops of which variant and size, and where.
CREATE OR REPLACE VIEW crop_windows AS
SELECT * EXCLUDE (rgb, depth, semantic, pick_location)
FROM crops_all;

-- One row per executed pick: the pick, its outcome, and its expert features (NULLs where none yet).
CREATE OR REPLACE VIEW pick_features AS
SELECT
    p.*,
    c.class_name AS target_class,
    f.* EXCLUDE (pick_id, scene_id, source_id, cell_id, date)
FROM picks AS p
LEFT JOIN features AS f USING (pick_id)
LEFT JOIN semantic_classes AS c ON c.semantic_class = f.semantic_class;

-- One row per pick and crop: the pick's outcome beside its crop window (no blobs).
CREATE OR REPLACE VIEW pick_crops AS
SELECT
    p.pick_id, p.scene_id, p.cell_id, p.date, p.tote_id, p.outcome_code, p.label,
    w.* EXCLUDE (pick_id, scene_id, source_id, cell_id, date)
FROM picks AS p
JOIN crop_windows AS w USING (pick_id);

-- Stored evaluation rows (`pickeval evaluate`): runs span cells, so the partition columns of their
-- files (cell_id '_all', date = the day of the run) are left out; created_at says when.
CREATE OR REPLACE VIEW evaluations AS
SELECT * EXCLUDE (cell_id, date)
FROM evaluations_all;

-- One row per pick and model that scored it: the pick's outcome beside the model's score. Only the
-- predictions of the pick as it is now: one scored from a source since re-ingested is stale.
CREATE OR REPLACE VIEW pick_predictions AS
SELECT
    p.pick_id, p.scene_id, p.cell_id, p.date, p.tote_id, p.attempt_stamp, p.outcome, p.outcome_code,
    p.label, c.class_name AS target_class,
    r.model_id, r.model_name, r.model_kind, r.score
FROM picks AS p
JOIN predictions AS r ON r.pick_id = p.pick_id AND r.source_id = p.source_id
LEFT JOIN features AS f ON f.pick_id = p.pick_id
LEFT JOIN semantic_classes AS c ON c.semantic_class = f.semantic_class;

-- Expert features of every logged candidate (`pickeval features --candidates`), newest feature set per
-- candidate, computed from its scene as the lake holds it now (rows of a re-ingested source are stale).
CREATE OR REPLACE VIEW candidate_features AS
SELECT f.*
FROM candidate_features_all AS f
JOIN scenes AS s ON s.scene_id = f.scene_id AND s.source_id = f.source_id
QUALIFY row_number() OVER (
    PARTITION BY f.scene_id, f.candidate_index ORDER BY f.feature_set_version DESC
) = 1;

-- One row per logged candidate and model that scored it (`pickeval predict --candidates`), with the
-- candidate's pose and logged picker score; current rows only, as in pick_predictions.
CREATE OR REPLACE VIEW candidate_predictions AS
SELECT
    c.scene_id, c.candidate_index, c.cell_id, c.date, c.target_instance_id, c.pixel_u, c.pixel_v,
    c.score AS picker_score, r.model_id, r.model_name, r.model_kind, r.score
FROM candidates AS c
JOIN scenes AS s ON s.scene_id = c.scene_id
JOIN candidate_predictions_all AS r
    ON r.scene_id = c.scene_id AND r.candidate_index = c.candidate_index AND r.source_id = s.source_id;
