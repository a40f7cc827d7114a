//! A table of results in the paper's shape: labelled rows (methods, runs, loss settings) and
//! named numeric columns, with the protocol it was measured under; rendered as markdown for
//! people, CSV for spreadsheets and JSON (serde) for scripts. Empty cells are numbers that do
//! not exist for that row (an up-to-scale run has no metric scale factor), never zeros.

use serde::{Deserialize, Serialize};

use crate::EvalError;

/// One column: its name (with the unit, e.g. `t_err (%)`) and how many decimals markdown shows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableColumn {
    /// The header, unit included.
    pub name: String,
    /// Decimals in markdown (CSV and JSON keep every digit).
    pub decimals: usize,
}

impl TableColumn {
    /// A column named `name` shown with `decimals` decimals.
    pub fn new(name: impl Into<String>, decimals: usize) -> Self {
        Self {
            name: name.into(),
            decimals,
        }
    }
}

/// One row: its label and one value per column (`None`: no such number for this row).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableRow {
    /// What the row is (a run, a method, a scaling).
    pub label: String,
    /// One cell per column.
    pub values: Vec<Option<f64>>,
}

/// A results table (the paper's Tables I–V).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResultTable {
    /// The table's title, e.g. "Table I: scale factor per sequence".
    pub title: String,
    /// How the numbers were measured (data, split, protocol, alignment).
    pub protocol: String,
    /// The columns, in order.
    pub columns: Vec<TableColumn>,
    /// The rows, in order.
    pub rows: Vec<TableRow>,
}

impl ResultTable {
    /// An empty table with these columns.
    pub fn new(
        title: impl Into<String>,
        protocol: impl Into<String>,
        columns: Vec<TableColumn>,
    ) -> Self {
        Self {
            title: title.into(),
            protocol: protocol.into(),
            columns,
            rows: Vec::new(),
        }
    }

    /// Appends a row; it must have one value per column.
    pub fn push_row(
        &mut self,
        label: impl Into<String>,
        values: Vec<Option<f64>>,
    ) -> Result<(), EvalError> {
        let label = label.into();
        if values.len() != self.columns.len() {
            return Err(EvalError::Invalid(format!(
                "table \"{}\": row \"{label}\" has {} values for {} columns",
                self.title,
                values.len(),
                self.columns.len()
            )));
        }
        self.rows.push(TableRow { label, values });
        Ok(())
    }

    /// The value in the row labelled `row` and the column named `column`, if both exist and
    /// the cell is not empty.
    pub fn value(&self, row: &str, column: &str) -> Option<f64> {
        let c = self.columns.iter().position(|col| col.name == column)?;
        self.rows.iter().find(|r| r.label == row)?.values[c]
    }

    /// A markdown table with the title as a heading and the protocol beneath it; empty cells
    /// show as `–`.
    pub fn to_markdown(&self) -> String {
        let mut out = format!("### {}\n\n{}\n\n", self.title, self.protocol);
        out.push_str("| |");
        for c in &self.columns {
            out.push_str(&format!(" {} |", c.name));
        }
        out.push_str("\n|---|");
        out.push_str(&"---:|".repeat(self.columns.len()));
        out.push('\n');
        for row in &self.rows {
            out.push_str(&format!("| {} |", row.label));
            for (value, column) in row.values.iter().zip(&self.columns) {
                match value {
                    Some(v) => out.push_str(&format!(" {v:.*} |", column.decimals)),
                    None => out.push_str(" – |"),
                }
            }
            out.push('\n');
        }
        out
    }

    /// CSV: a header `label,<column names>`, then one line per row with every digit; empty
    /// cells stay empty.
    pub fn to_csv(&self) -> Result<String, EvalError> {
        let mut writer = csv::Writer::from_writer(Vec::new());
        let csv_err = |e: csv::Error| EvalError::Invalid(format!("writing CSV: {e}"));
        let header = std::iter::once("label").chain(self.columns.iter().map(|c| c.name.as_str()));
        writer.write_record(header).map_err(csv_err)?;
        for row in &self.rows {
            let cells = std::iter::once(row.label.clone()).chain(
                row.values
                    .iter()
                    .map(|v| v.map(|v| v.to_string()).unwrap_or_default()),
            );
            writer.write_record(cells).map_err(csv_err)?;
        }
        let bytes = writer
            .into_inner()
            .map_err(|e| EvalError::Invalid(format!("writing CSV: {e}")))?;
        String::from_utf8(bytes).map_err(|e| EvalError::Invalid(format!("writing CSV: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> ResultTable {
        let mut t = ResultTable::new(
            "Table I: scale factor",
            "synthetic world, test split",
            vec![TableColumn::new("s mean", 3), TableColumn::new("s std", 2)],
        );
        t.push_row("scaled", vec![Some(1.0123456), Some(0.05)])
            .unwrap();
        t.push_row("unscaled, no plane", vec![None, None]).unwrap();
        t
    }

    #[test]
    fn rows_must_fill_every_column() {
        let err = table().push_row("short", vec![Some(1.0)]).unwrap_err();
        assert!(err.to_string().contains("1 values for 2 columns"), "{err}");
    }

    #[test]
    fn markdown_rounds_and_marks_empty_cells() {
        let md = table().to_markdown();
        assert!(md.starts_with("### Table I: scale factor\n\nsynthetic world, test split\n"));
        assert!(
            md.contains("| | s mean | s std |\n|---|---:|---:|\n"),
            "{md}"
        );
        assert!(md.contains("| scaled | 1.012 | 0.05 |"), "{md}");
        assert!(md.contains("| unscaled, no plane | – | – |"), "{md}");
    }

    #[test]
    fn csv_keeps_every_digit_and_json_round_trips() {
        let t = table();
        let csv = t.to_csv().unwrap();
        assert_eq!(
            csv,
            "label,s mean,s std\nscaled,1.0123456,0.05\n\"unscaled, no plane\",,\n"
        );
        let back: ResultTable = serde_json::from_str(&serde_json::to_string(&t).unwrap()).unwrap();
        assert_eq!(back, t);
        assert_eq!(t.value("scaled", "s mean"), Some(1.0123456));
        assert_eq!(t.value("unscaled, no plane", "s mean"), None);
        assert_eq!(t.value("scaled", "no such column"), None);
    }
}
