-- Uploaded structures (PDB files or OpenMM System XML) that MD job specs name by id
-- (`{"upload": "<id>"}`). The file is `<data>/structures/<id>.pdb` (or `.xml`, `.xml.gz` when
-- gzip = 1), named from the id and format only. Times are Unix milliseconds (UTC).
CREATE TABLE structures (
    seq         INTEGER PRIMARY KEY AUTOINCREMENT,
    id          TEXT    NOT NULL UNIQUE,
    format      TEXT    NOT NULL CHECK (format IN ('pdb', 'openmm-system-xml')),
    gzip        INTEGER NOT NULL DEFAULT 0,
    name        TEXT,
    bytes       INTEGER NOT NULL,
    -- Atom count (PDB only; NULL for a System XML, which is read when a job runs).
    atoms       INTEGER,
    -- Orthorhombic box edges in Å from CRYST1; NULL when the file has none.
    box_a       REAL,
    box_b       REAL,
    box_c       REAL,
    sha256      TEXT    NOT NULL,
    created_at  INTEGER NOT NULL
);
