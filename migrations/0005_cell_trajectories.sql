-- Trajectories of CPD particles with cell labels (LAMMPS text dumps, extended XYZ), uploaded
-- for cpd.analyze: they need no topology (structure_id NULL exactly for them) and record their
-- steps, cells, whether the particles carry a type column and the first frame's box (JSON:
-- {"lo": [x, y, z], "hi": [x, y, z], "periodic": [x, y, z]}, the file's length unit) instead of
-- times in ps (NULL for them). SQLite cannot alter a CHECK constraint, so the table is rebuilt
-- with its rows.
CREATE TABLE trajectories_new (
    seq           INTEGER PRIMARY KEY AUTOINCREMENT,
    id            TEXT    NOT NULL UNIQUE,
    structure_id  TEXT,
    format        TEXT    NOT NULL
                  CHECK (format IN ('dcd', 'xtc', 'trr', 'lammps-dump', 'xyz')),
    name          TEXT,
    bytes         INTEGER NOT NULL,
    atoms         INTEGER NOT NULL,
    frames        INTEGER NOT NULL,
    first_time_ps REAL,
    last_time_ps  REAL,
    -- Every frame has a box (else the topology's box is used).
    has_box       INTEGER NOT NULL,
    sha256        TEXT    NOT NULL,
    created_at    INTEGER NOT NULL,
    cells         INTEGER,
    first_step    INTEGER,
    last_step     INTEGER,
    has_types     INTEGER,
    box_bounds    TEXT,
    CHECK ((structure_id IS NULL) = (format IN ('lammps-dump', 'xyz'))),
    CHECK ((first_time_ps IS NULL) = (format IN ('lammps-dump', 'xyz'))),
    CHECK ((cells IS NULL) = (format IN ('dcd', 'xtc', 'trr')))
);
INSERT INTO trajectories_new (seq, id, structure_id, format, name, bytes, atoms, frames,
                              first_time_ps, last_time_ps, has_box, sha256, created_at)
    SELECT seq, id, structure_id, format, name, bytes, atoms, frames, first_time_ps,
           last_time_ps, has_box, sha256, created_at FROM trajectories;
DROP TABLE trajectories;
ALTER TABLE trajectories_new RENAME TO trajectories;
