//! Readers for the shared real datasets. Paths resolve from the crate so that CI, which
//! clones the repository beside `shared/`, finds them too.

use std::path::PathBuf;

/// `../shared/data/<rel>` seen from the repository root.
pub fn path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(rel)
}

/// Rows of numbers of a CSV file; a first row that is not numeric (a header) and `#` lines
/// are skipped.
pub fn numeric_rows(rel: &str) -> Vec<Vec<f64>> {
    let p = path(rel);
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .comment(Some(b'#'))
        .flexible(true)
        .from_path(&p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let parsed: Result<Vec<f64>, _> = record.iter().map(|f| f.trim().parse::<f64>()).collect();
        match parsed {
            Ok(row) => rows.push(row),
            Err(_) if rows.is_empty() => {} // header
            Err(e) => panic!("{}: bad row {record:?}: {e}", p.display()),
        }
    }
    rows
}
