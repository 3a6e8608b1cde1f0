-- Each version's study file and teaching bundle, as served: a participant who enrolled in a
-- version is served, scored and exported under it after the server moves to a newer one,
-- and the export's codebook quotes each version's own wording. NULL for versions served
-- before they were kept (their participants finish under the version served now).
ALTER TABLE study_versions ADD COLUMN study_file TEXT;
ALTER TABLE study_versions ADD COLUMN bundle TEXT CHECK (bundle IS NULL OR json_valid(bundle));
