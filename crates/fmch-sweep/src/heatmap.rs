//! Shaping sweep tables into pictures, without I/O: select rows
//! (`--where`), pivot them onto a two-axis grid, reduce the rows that fall
//! into one cell, and choose the colour of every cell.
//!
//! The input is a [`Frame`]: plain column vectors (read from Parquet by the
//! caller, e.g. with [`Frame::from_batches`]). The outputs are plain data
//! the `fmch plot` command draws: a [`Grid`] of [`Cell`]s for a heatmap,
//! [`BasinMap`]s (rectangles of their own size and the gait) for a `basin`
//! sweep, [`Curve`]s for a continuation table, and a [`Scale`] mapping
//! values to colours.
//!
//! * [`parse_where`] reads `name = value and name <= value ...`; [`select`]
//!   returns the rows that satisfy every condition.
//! * [`pivot`] groups the selected rows by their `(x, y)` values and
//!   reduces each group with a [`Reduce`] (min, max, mean, first, the
//!   fraction of stable points, or the commonest label). A cell where no row
//!   has a value of a numeric colour column is a failure cell: it carries
//!   the commonest [`OUTCOME`] label of its rows (the failure reason).
//! * [`add_outcome`] derives the [`OUTCOME`] column: `stable`, `unstable`,
//!   `survived`, else the failure reason (or the status).

use arrow_array::{Array, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use std::collections::{BTreeMap, HashMap};

/// The derived column [`add_outcome`] adds: what happened at a row, as a
/// label (`stable`, `unstable`, `survived`, or a failure reason).
pub const OUTCOME: &str = "outcome";

/// Most distinct values an axis of a heatmap may have (a sampled variable
/// is not a grid axis).
pub const MAX_AXIS_VALUES: usize = 1000;

/// Why a picture cannot be made from the data asked for.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlotError {
    /// A column name that the table does not have.
    #[error("unknown column `{name}` for {role}; available: {}", available.join(", "))]
    UnknownColumn {
        /// Where it was used: `--x`, `--color`, `--where`, ...
        role: String,
        /// The name given.
        name: String,
        /// The names that would work.
        available: Vec<String>,
    },
    /// A `--where` text that is not a list of simple conditions.
    #[error(
        "cannot read --where `{text}`: {why}; accepted: conditions `NAME OP VALUE` joined by `and`, \
         OP one of = != < <= > >=, VALUE a number, true, false or a word ('quoted' when it has spaces)"
    )]
    BadWhere {
        /// The text given.
        text: String,
        /// What is wrong.
        why: String,
    },
    /// A condition or option that does not fit the column's type.
    #[error("{what}")]
    TypeMismatch {
        /// The message, naming the column and its type.
        what: String,
    },
    /// The selection left no rows.
    #[error("no rows to plot: {why}")]
    Empty {
        /// Which filter left nothing.
        why: String,
    },
    /// An axis with too many distinct values to be a grid axis.
    #[error(
        "column `{column}` has {n} distinct values among the rows selected (at most {MAX_AXIS_VALUES}): \
         not a grid axis; pick one with --x / --y or fix it with --where"
    )]
    NotAnAxis {
        /// The column.
        column: String,
        /// Its number of distinct values.
        n: usize,
    },
    /// Columns of unequal length, or of a type the frame does not hold.
    #[error("bad table: {0}")]
    BadTable(String),
}

// ----------------------------------------------------------------- frame

/// One column's values; nulls are `None`.
#[derive(Debug, Clone, PartialEq)]
pub enum Values {
    /// 64-bit floats.
    F64(Vec<Option<f64>>),
    /// 64-bit integers.
    I64(Vec<Option<i64>>),
    /// Text.
    Str(Vec<Option<String>>),
    /// Booleans.
    Bool(Vec<Option<bool>>),
}

impl Values {
    fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::I64(v) => v.len(),
            Values::Str(v) => v.len(),
            Values::Bool(v) => v.len(),
        }
    }
    /// Whether the values are numbers (f64 or i64).
    pub fn is_numeric(&self) -> bool {
        matches!(self, Values::F64(_) | Values::I64(_))
    }
    /// Row `i` as a number (f64, i64); `None` for null, NaN or text.
    pub fn num(&self, i: usize) -> Option<f64> {
        match self {
            Values::F64(v) => v[i].filter(|x| !x.is_nan()),
            Values::I64(v) => v[i].map(|x| x as f64),
            _ => None,
        }
    }
    /// Row `i` as a label: text as is, booleans `true` / `false`, numbers
    /// in shortest form; `None` for null.
    pub fn label(&self, i: usize) -> Option<String> {
        match self {
            Values::F64(v) => v[i].map(|x| format!("{x}")),
            Values::I64(v) => v[i].map(|x| x.to_string()),
            Values::Str(v) => v[i].clone(),
            Values::Bool(v) => v[i].map(|b| b.to_string()),
        }
    }
    fn type_name(&self) -> &'static str {
        match self {
            Values::F64(_) => "f64",
            Values::I64(_) => "i64",
            Values::Str(_) => "string",
            Values::Bool(_) => "bool",
        }
    }
    fn append(&mut self, other: Values) -> Result<(), PlotError> {
        match (self, other) {
            (Values::F64(a), Values::F64(b)) => a.extend(b),
            (Values::I64(a), Values::I64(b)) => a.extend(b),
            (Values::Str(a), Values::Str(b)) => a.extend(b),
            (Values::Bool(a), Values::Bool(b)) => a.extend(b),
            (a, b) => {
                return Err(PlotError::BadTable(format!(
                    "a column is {} in one file and {} in another",
                    a.type_name(),
                    b.type_name()
                )));
            }
        }
        Ok(())
    }
}

/// A table as named column vectors of equal length.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    names: Vec<String>,
    columns: Vec<Values>,
}

impl Frame {
    /// An empty frame.
    pub fn new() -> Self {
        Frame::default()
    }

    /// Adds (or replaces) a column; its length must match the others.
    pub fn push(&mut self, name: &str, values: Values) -> Result<(), PlotError> {
        if !self.columns.is_empty() && values.len() != self.rows() {
            return Err(PlotError::BadTable(format!(
                "column `{name}` has {} rows, the others {}",
                values.len(),
                self.rows()
            )));
        }
        match self.names.iter().position(|n| n == name) {
            Some(i) => self.columns[i] = values,
            None => {
                self.names.push(name.to_string());
                self.columns.push(values);
            }
        }
        Ok(())
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, Values::len)
    }

    /// The column names, in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Column `name`, if the frame has it.
    pub fn get(&self, name: &str) -> Option<&Values> {
        self.names.iter().position(|n| n == name).map(|i| &self.columns[i])
    }

    /// Column `name`, or [`PlotError::UnknownColumn`] naming `role` and
    /// listing the columns there are.
    pub fn column(&self, name: &str, role: &str) -> Result<&Values, PlotError> {
        self.get(name).ok_or_else(|| PlotError::UnknownColumn {
            role: role.to_string(),
            name: name.to_string(),
            available: self.names.clone(),
        })
    }

    /// The rows of record batches (every batch must have the same columns
    /// of types f64, i64, utf8 or bool; other types are skipped).
    pub fn from_batches(batches: &[RecordBatch]) -> Result<Frame, PlotError> {
        let mut f = Frame::new();
        for (k, b) in batches.iter().enumerate() {
            let schema = b.schema();
            let mut seen = 0;
            for (field, col) in schema.fields().iter().zip(b.columns()) {
                let any = col.as_any();
                let v = if let Some(a) = any.downcast_ref::<Float64Array>() {
                    Values::F64(a.iter().collect())
                } else if let Some(a) = any.downcast_ref::<Int64Array>() {
                    Values::I64(a.iter().collect())
                } else if let Some(a) = any.downcast_ref::<StringArray>() {
                    Values::Str(a.iter().map(|s| s.map(str::to_string)).collect())
                } else if let Some(a) = any.downcast_ref::<BooleanArray>() {
                    Values::Bool(a.iter().collect())
                } else {
                    continue;
                };
                seen += 1;
                let name = field.name();
                if k == 0 {
                    f.names.push(name.clone());
                    f.columns.push(v);
                } else {
                    let i = f.names.iter().position(|n| n == name).ok_or_else(|| {
                        PlotError::BadTable(format!("column `{name}` is missing from the first file"))
                    })?;
                    f.columns[i].append(v)?;
                }
            }
            if k > 0 && seen != f.names.len() {
                return Err(PlotError::BadTable("the files do not have the same columns".into()));
            }
        }
        Ok(f)
    }
}

/// Adds the [`OUTCOME`] column from `status`, `stable` and
/// `failure_reason` (those present): `stable` / `unstable` for a converged
/// gait, `survived` for a survived walk, `converged` / `walking` as they
/// are, else the failure reason, else the status.
pub fn add_outcome(frame: &mut Frame) -> Result<(), PlotError> {
    let n = frame.rows();
    let status = frame.get("status");
    let stable = frame.get("stable");
    let reason = frame.get("failure_reason");
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let s = status.and_then(|c| c.label(i));
        let label = match s.as_deref() {
            Some("converged") => match stable.and_then(|c| c.label(i)).as_deref() {
                Some("true") => Some("stable".to_string()),
                Some("false") => Some("unstable".to_string()),
                _ => Some("converged".to_string()),
            },
            Some("survived") => Some("survived".to_string()),
            _ => reason.and_then(|c| c.label(i)).or(s),
        };
        out.push(label);
    }
    frame.push(OUTCOME, Values::Str(out))
}

// ----------------------------------------------------------------- where

/// A comparison of a `--where` condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// `=` (or `==`): numbers within `1e-9 max(1, |a|, |b|)`.
    Eq,
    /// `!=`.
    Ne,
    /// `<`.
    Lt,
    /// `<=` (with the same tolerance as `=`).
    Le,
    /// `>`.
    Gt,
    /// `>=` (with the same tolerance as `=`).
    Ge,
}

impl Op {
    fn symbol(self) -> &'static str {
        match self {
            Op::Eq => "=",
            Op::Ne => "!=",
            Op::Lt => "<",
            Op::Le => "<=",
            Op::Gt => ">",
            Op::Ge => ">=",
        }
    }
}

/// The value of a condition.
#[derive(Debug, Clone, PartialEq)]
pub enum Literal {
    /// A number.
    Num(f64),
    /// `true` or `false`.
    Bool(bool),
    /// A word or a quoted text.
    Text(String),
}

impl std::fmt::Display for Literal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Literal::Num(x) => write!(f, "{x}"),
            Literal::Bool(b) => write!(f, "{b}"),
            Literal::Text(s) => write!(f, "'{s}'"),
        }
    }
}

/// One condition `column op value`.
#[derive(Debug, Clone, PartialEq)]
pub struct Condition {
    /// The column name.
    pub column: String,
    /// The comparison.
    pub op: Op,
    /// The value.
    pub value: Literal,
}

impl std::fmt::Display for Condition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {} {}", self.column, self.op.symbol(), self.value)
    }
}

#[derive(Debug, PartialEq)]
enum Token {
    Word(String),
    Quoted(String),
    Op(Op),
}

fn tokens(text: &str) -> Result<Vec<Token>, PlotError> {
    let bad = |why: String| PlotError::BadWhere { text: text.to_string(), why };
    let mut out = Vec::new();
    let chars: Vec<char> = text.chars().collect();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if c.is_whitespace() {
            i += 1;
        } else if c == '\'' || c == '"' {
            let end = chars[i + 1..].iter().position(|&d| d == c).ok_or_else(|| bad(format!("unclosed {c}")))?;
            out.push(Token::Quoted(chars[i + 1..i + 1 + end].iter().collect()));
            i += end + 2;
        } else if "=!<>".contains(c) {
            let two: String = chars[i..(i + 2).min(chars.len())].iter().collect();
            let (op, len) = match two.as_str() {
                "<=" => (Op::Le, 2),
                ">=" => (Op::Ge, 2),
                "!=" => (Op::Ne, 2),
                "==" => (Op::Eq, 2),
                _ => match c {
                    '=' => (Op::Eq, 1),
                    '<' => (Op::Lt, 1),
                    '>' => (Op::Gt, 1),
                    _ => return Err(bad("`!` must be followed by `=`".into())),
                },
            };
            out.push(Token::Op(op));
            i += len;
        } else if c.is_alphanumeric() || "_.+-".contains(c) {
            let start = i;
            while i < chars.len() && (chars[i].is_alphanumeric() || "_.+-".contains(chars[i])) {
                i += 1;
            }
            out.push(Token::Word(chars[start..i].iter().collect()));
        } else {
            return Err(bad(format!("unexpected `{c}`")));
        }
    }
    Ok(out)
}

fn is_name(s: &str) -> bool {
    let mut c = s.chars();
    c.next().is_some_and(|f| f.is_ascii_alphabetic() || f == '_') && c.all(|x| x.is_ascii_alphanumeric() || x == '_')
}

/// Parses `--where`: conditions `NAME OP VALUE` joined by `and` (any case),
/// `OP` one of `= == != < <= > >=`, `VALUE` a number, `true`, `false`, a
/// word, or a text in single or double quotes. Anything else (`or`,
/// parentheses, a missing value) is refused, saying what is accepted. An
/// empty text is no condition.
pub fn parse_where(text: &str) -> Result<Vec<Condition>, PlotError> {
    let bad = |why: String| PlotError::BadWhere { text: text.to_string(), why };
    let toks = tokens(text)?;
    let mut out = Vec::new();
    let mut i = 0;
    while i < toks.len() {
        if i > 0 {
            match &toks[i] {
                Token::Word(w) if w.eq_ignore_ascii_case("and") => i += 1,
                Token::Word(w) if w.eq_ignore_ascii_case("or") => {
                    return Err(bad("`or` is not supported (only `and`)".into()));
                }
                _ => {
                    return Err(bad(format!(
                        "expected `and` after `{}`",
                        out.last().map_or(String::new(), |c: &Condition| c.to_string())
                    )));
                }
            }
        }
        let column = match toks.get(i) {
            Some(Token::Word(w)) if is_name(w) => w.clone(),
            Some(Token::Word(w)) => return Err(bad(format!("`{w}` is not a column name"))),
            Some(_) => return Err(bad("a condition must start with a column name".into())),
            None => return Err(bad("nothing after the last `and`".into())),
        };
        let op = match toks.get(i + 1) {
            Some(Token::Op(op)) => *op,
            _ => return Err(bad(format!("expected a comparison after `{column}`"))),
        };
        let value = match toks.get(i + 2) {
            Some(Token::Quoted(s)) => Literal::Text(s.clone()),
            Some(Token::Word(w)) if w.eq_ignore_ascii_case("and") && toks.get(i + 3).is_none() => {
                return Err(bad(format!("expected a value after `{column} {}`", op.symbol())));
            }
            Some(Token::Word(w)) => match w.as_str() {
                "true" => Literal::Bool(true),
                "false" => Literal::Bool(false),
                _ => match w.parse::<f64>() {
                    Ok(x) if x.is_finite() => Literal::Num(x),
                    Ok(_) => return Err(bad(format!("`{w}` is not a finite number"))),
                    Err(_) => Literal::Text(w.clone()),
                },
            },
            _ => return Err(bad(format!("expected a value after `{column} {}`", op.symbol()))),
        };
        out.push(Condition { column, op, value });
        i += 3;
    }
    Ok(out)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

fn check(c: &Condition, col: &Values) -> Result<(), PlotError> {
    let mismatch = |what: String| Err(PlotError::TypeMismatch { what });
    match (col, &c.value) {
        (Values::F64(_) | Values::I64(_), Literal::Num(_)) => Ok(()),
        (Values::F64(_) | Values::I64(_), v) => {
            mismatch(format!("--where `{c}`: column `{}` holds numbers, {v} is not one", c.column))
        }
        (Values::Bool(_), Literal::Bool(_)) if matches!(c.op, Op::Eq | Op::Ne) => Ok(()),
        (Values::Bool(_), _) => {
            mismatch(format!("--where `{c}`: column `{}` is true/false: use `= true` or `= false`", c.column))
        }
        (Values::Str(_), _) if matches!(c.op, Op::Eq | Op::Ne) => Ok(()),
        (Values::Str(_), _) => {
            mismatch(format!("--where `{c}`: column `{}` holds text: only = and != compare it", c.column))
        }
    }
}

fn holds(c: &Condition, col: &Values, i: usize) -> bool {
    match (&c.value, col) {
        (Literal::Num(b), _) => {
            let Some(a) = col.num(i) else { return false };
            let b = *b;
            match c.op {
                Op::Eq => close(a, b),
                Op::Ne => !close(a, b),
                Op::Lt => a < b && !close(a, b),
                Op::Le => a < b || close(a, b),
                Op::Gt => a > b && !close(a, b),
                Op::Ge => a > b || close(a, b),
            }
        }
        (lit, _) => {
            let Some(a) = col.label(i) else { return false };
            let b = match lit {
                Literal::Bool(x) => x.to_string(),
                Literal::Text(s) => s.clone(),
                Literal::Num(_) => return false,
            };
            (a == b) == (c.op == Op::Eq)
        }
    }
}

/// The rows (indices) of `frame` that satisfy every condition; a null
/// never satisfies one. Unknown columns and conditions that do not fit a
/// column's type are errors; an empty result is not (see [`pivot`]).
pub fn select(frame: &Frame, conditions: &[Condition]) -> Result<Vec<usize>, PlotError> {
    let cols: Vec<&Values> = conditions.iter().map(|c| frame.column(&c.column, "--where")).collect::<Result<_, _>>()?;
    for (c, col) in conditions.iter().zip(&cols) {
        check(c, col)?;
    }
    Ok((0..frame.rows()).filter(|&i| conditions.iter().zip(&cols).all(|(c, col)| holds(c, col, i))).collect())
}

// ----------------------------------------------------------------- pivot

/// How the rows that fall into one cell are combined.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reduce {
    /// Smallest value (e.g. the best multiplier over the other axes).
    Min,
    /// Largest value.
    Max,
    /// Mean of the values.
    Mean,
    /// The row that comes first (smallest row index).
    First,
    /// Fraction of the cell's rows whose `stable` column is true.
    StableFraction,
    /// The commonest label (ties: the one first in [`label_order`]).
    Mode,
}

impl Reduce {
    /// The names accepted by [`Reduce::parse`].
    pub const NAMES: [&'static str; 6] = ["min", "max", "mean", "first", "stable-fraction", "mode"];

    /// Parses `min`, `max`, `mean`, `first`, `stable-fraction`, `mode`.
    pub fn parse(s: &str) -> Option<Reduce> {
        Some(match s {
            "min" => Reduce::Min,
            "max" => Reduce::Max,
            "mean" => Reduce::Mean,
            "first" => Reduce::First,
            "stable-fraction" | "stable_fraction" => Reduce::StableFraction,
            "mode" => Reduce::Mode,
            _ => return None,
        })
    }

    /// The name, as [`Reduce::parse`] reads it.
    pub fn name(self) -> &'static str {
        match self {
            Reduce::Min => "min",
            Reduce::Max => "max",
            Reduce::Mean => "mean",
            Reduce::First => "first",
            Reduce::StableFraction => "stable-fraction",
            Reduce::Mode => "mode",
        }
    }

    /// The default for a colour column: [`Reduce::Min`] for numbers (for a
    /// multiplier: the best over the axes reduced), [`Reduce::Mode`] for
    /// labels.
    pub fn default_for(numeric: bool) -> Reduce {
        if numeric { Reduce::Min } else { Reduce::Mode }
    }
}

/// One cell of a picture.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    /// No row fell here.
    Empty,
    /// A number, coloured by the [`Scale`].
    Value(f64),
    /// A label (a category, or the failure reason of a cell without a
    /// value), coloured by [`label_colors`].
    Label(String),
}

/// The heatmap asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct PivotSpec<'a> {
    /// The column along x.
    pub x: &'a str,
    /// The column along y.
    pub y: &'a str,
    /// The colour column (ignored by [`Reduce::StableFraction`], which
    /// reads `stable`).
    pub color: &'a str,
    /// How rows of one cell are combined.
    pub reduce: Reduce,
    /// The label column of cells without a value (usually [`OUTCOME`]),
    /// when the frame has it.
    pub fallback: Option<&'a str>,
}

/// A heatmap: cells over the distinct values of two columns.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Distinct x values, increasing.
    pub xs: Vec<f64>,
    /// Distinct y values, increasing.
    pub ys: Vec<f64>,
    /// Cells, row-major by y: cell `(i, j)` (x index `i`, y index `j`) is
    /// `cells[j * xs.len() + i]`.
    pub cells: Vec<Cell>,
    /// Whether the cells hold values (a numeric colour or the stable
    /// fraction) rather than labels only.
    pub numeric: bool,
    /// Most rows that fell into one cell.
    pub max_rows_per_cell: usize,
    /// Rows used.
    pub rows: usize,
}

impl Grid {
    /// Cell `(i, j)`.
    pub fn cell(&self, i: usize, j: usize) -> &Cell {
        &self.cells[j * self.xs.len() + i]
    }

    /// The distinct labels of the cells, with the number of cells of each,
    /// in the order [`label_order`] gives.
    pub fn labels(&self) -> Vec<(String, usize)> {
        let mut m: BTreeMap<&str, usize> = BTreeMap::new();
        for c in &self.cells {
            if let Cell::Label(l) = c {
                *m.entry(l.as_str()).or_default() += 1;
            }
        }
        let mut v: Vec<(String, usize)> = m.into_iter().map(|(k, n)| (k.to_string(), n)).collect();
        v.sort_by_key(|a| label_order(&a.0));
        v
    }

    /// The values of the cells that hold one.
    pub fn values(&self) -> impl Iterator<Item = f64> + '_ {
        self.cells.iter().filter_map(|c| if let Cell::Value(v) = c { Some(*v) } else { None })
    }
}

/// Sort key of labels: the good outcomes first (`stable`, `converged`,
/// `survived`, `walking`, `unstable`), then the rest alphabetically.
pub fn label_order(label: &str) -> (usize, String) {
    let rank = ["stable", "converged", "survived", "walking", "unstable"].iter().position(|l| *l == label);
    (rank.unwrap_or(usize::MAX), label.to_string())
}

/// The commonest label; a tie goes to the label that comes first in
/// [`label_order`] (a gait before a failure).
fn mode<'a>(labels: impl Iterator<Item = &'a str>) -> Option<String> {
    let mut m: BTreeMap<&str, usize> = BTreeMap::new();
    for l in labels {
        *m.entry(l).or_default() += 1;
    }
    let mut v: Vec<(&str, usize)> = m.into_iter().collect();
    v.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| label_order(a.0).cmp(&label_order(b.0))));
    v.first().map(|(l, _)| l.to_string())
}

fn distinct(col: &Values, rows: &[usize], name: &str, role: &str) -> Result<Vec<f64>, PlotError> {
    if !col.is_numeric() {
        return Err(PlotError::TypeMismatch {
            what: format!("{role} `{name}` is a {} column: an axis must hold numbers", col.type_name()),
        });
    }
    let mut v: Vec<f64> = rows.iter().filter_map(|&i| col.num(i)).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    if v.len() > MAX_AXIS_VALUES {
        return Err(PlotError::NotAnAxis { column: name.to_string(), n: v.len() });
    }
    Ok(v)
}

fn index_of(sorted: &[f64], v: f64) -> Option<usize> {
    sorted.binary_search_by(|p| p.total_cmp(&v)).ok()
}

/// Pivots the rows `rows` of `frame` onto the grid of the distinct values
/// of `spec.x` and `spec.y` (rows with a null there are left out) and
/// reduces each cell's rows with `spec.reduce`:
///
/// * numeric colour, `min` / `max` / `mean` / `first`: over the rows with a
///   value; a cell where no row has one gets the commonest `fallback` label
///   of its rows (its failure), else `no value`;
/// * `stable-fraction`: the share of the cell's rows with `stable` true;
///   a cell where no row has a gait (`stable` null in every row) gets its
///   commonest `fallback` label;
/// * a label colour (text or bool), `mode` / `first`: the commonest (or
///   first) label; `min` / `max` / `mean` are refused.
///
/// Errors: unknown columns (listing the available ones), a non-numeric
/// axis, an axis with more than [`MAX_AXIS_VALUES`] values, no rows.
pub fn pivot(frame: &Frame, rows: &[usize], spec: &PivotSpec<'_>) -> Result<Grid, PlotError> {
    let xc = frame.column(spec.x, "--x")?;
    let yc = frame.column(spec.y, "--y")?;
    let color = if spec.reduce == Reduce::StableFraction {
        frame.column("stable", "--reduce stable-fraction")?
    } else {
        frame.column(spec.color, "--color")?
    };
    let numeric = color.is_numeric() || spec.reduce == Reduce::StableFraction;
    if !numeric && matches!(spec.reduce, Reduce::Min | Reduce::Max | Reduce::Mean) {
        return Err(PlotError::TypeMismatch {
            what: format!(
                "--reduce {} needs a numeric colour column; `{}` is {}: use --reduce mode or first",
                spec.reduce.name(),
                spec.color,
                color.type_name()
            ),
        });
    }
    if numeric && spec.reduce == Reduce::Mode {
        return Err(PlotError::TypeMismatch {
            what: format!(
                "--reduce mode is for label columns; `{}` holds numbers: use min, max, mean, first or stable-fraction",
                spec.color
            ),
        });
    }
    for (c, n, role) in [(xc, spec.x, "--x"), (yc, spec.y, "--y")] {
        if !c.is_numeric() {
            return Err(PlotError::TypeMismatch {
                what: format!("{role} `{n}` is a {} column: an axis must hold numbers", c.type_name()),
            });
        }
    }
    let fallback = spec.fallback.and_then(|f| frame.get(f));
    let rows: Vec<usize> = rows.iter().copied().filter(|&i| xc.num(i).is_some() && yc.num(i).is_some()).collect();
    if rows.is_empty() {
        return Err(PlotError::Empty { why: format!("no selected row has both `{}` and `{}`", spec.x, spec.y) });
    }
    let xs = distinct(xc, &rows, spec.x, "--x")?;
    let ys = distinct(yc, &rows, spec.y, "--y")?;
    let (nx, ny) = (xs.len(), ys.len());
    let mut groups: Vec<Vec<usize>> = vec![Vec::new(); nx * ny];
    for &r in &rows {
        let (Some(i), Some(j)) = (xc.num(r).and_then(|v| index_of(&xs, v)), yc.num(r).and_then(|v| index_of(&ys, v)))
        else {
            continue;
        };
        groups[j * nx + i].push(r);
    }
    let fail = |g: &[usize]| {
        let labels: Vec<String> = g.iter().filter_map(|&r| fallback.and_then(|f| f.label(r))).collect();
        Cell::Label(mode(labels.iter().map(String::as_str)).unwrap_or_else(|| "no value".to_string()))
    };
    let cells = groups
        .iter()
        .map(|g| {
            if g.is_empty() {
                return Cell::Empty;
            }
            match spec.reduce {
                Reduce::StableFraction => {
                    if g.iter().all(|&r| color.label(r).is_none()) {
                        return fail(g);
                    }
                    let n = g.iter().filter(|&&r| color.label(r).as_deref() == Some("true")).count();
                    Cell::Value(n as f64 / g.len() as f64)
                }
                _ if numeric => {
                    let vals: Vec<f64> = g.iter().filter_map(|&r| color.num(r)).collect();
                    if vals.is_empty() {
                        return fail(g);
                    }
                    Cell::Value(match spec.reduce {
                        Reduce::Min => vals.iter().copied().fold(f64::INFINITY, f64::min),
                        Reduce::Max => vals.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                        Reduce::Mean => vals.iter().sum::<f64>() / vals.len() as f64,
                        _ => vals[0],
                    })
                }
                Reduce::First => g.iter().find_map(|&r| color.label(r)).map_or(Cell::Label("null".into()), Cell::Label),
                _ => {
                    let labels: Vec<String> =
                        g.iter().map(|&r| color.label(r).unwrap_or_else(|| "null".into())).collect();
                    mode(labels.iter().map(String::as_str)).map_or(Cell::Empty, Cell::Label)
                }
            }
        })
        .collect();
    let max_rows_per_cell = groups.iter().map(Vec::len).max().unwrap_or(0);
    Ok(Grid { xs, ys, cells, numeric, max_rows_per_cell, rows: rows.len() })
}

/// The columns among `candidates` that take several distinct values
/// among `rows` while `x` and `y` are held fixed, i.e. the ones a cell
/// reduces over, with their number of distinct values (null counts as a
/// value). Used for titles: "min over mu (9), c (9)".
pub fn reduced_over(frame: &Frame, rows: &[usize], candidates: &[&str]) -> Vec<(String, usize)> {
    candidates
        .iter()
        .filter_map(|&name| {
            let col = frame.get(name)?;
            let mut seen: Vec<String> = rows.iter().map(|&r| col.label(r).unwrap_or_default()).collect();
            seen.sort();
            seen.dedup();
            (seen.len() > 1).then(|| (name.to_string(), seen.len()))
        })
        .collect()
}

/// The grid axes in spec order, from the text of `_spec.toml`: the `name`
/// of every `[[axis]]` (any analysis; the spec is not validated here).
pub fn spec_axes(spec_text: &str) -> Vec<String> {
    let Ok(t) = spec_text.parse::<toml::Table>() else { return Vec::new() };
    let Some(axes) = t.get("axis").and_then(|a| a.as_array()) else { return Vec::new() };
    axes.iter().filter_map(|a| a.get("name").and_then(|n| n.as_str()).map(str::to_string)).collect()
}

/// The `analysis` of the text of `_spec.toml` (`fixed-points`, `survival`,
/// `basin`, ...), if it names one.
pub fn spec_analysis(spec_text: &str) -> Option<String> {
    let t = spec_text.parse::<toml::Table>().ok()?;
    t.get("analysis").and_then(|a| a.as_str()).map(str::to_string)
}

/// Of `axes`, those that take more than one distinct value in `frame`
/// (among `rows`), in the order given.
pub fn varying_axes(frame: &Frame, rows: &[usize], axes: &[String]) -> Vec<String> {
    axes.iter()
        .filter(|a| {
            frame.get(a).is_some_and(|c| {
                let mut first = None;
                rows.iter().filter_map(|&r| c.num(r)).any(|v| *first.get_or_insert(v) != v)
            })
        })
        .cloned()
        .collect()
}

// ----------------------------------------------------------------- colours

/// A colour scale for numeric cells.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scale {
    /// Viridis from `lo` to `hi` (values outside are clamped).
    Sequential {
        /// Value of the first colour.
        lo: f64,
        /// Value of the last colour.
        hi: f64,
    },
    /// Blue below `mid`, pale yellow at `mid`, red above (values outside
    /// `[lo, hi]` are clamped): for multipliers, `mid` = 1 is the stability
    /// boundary.
    Diverging {
        /// Value of the deepest blue.
        lo: f64,
        /// Value of the middle colour.
        mid: f64,
        /// Value of the deepest red.
        hi: f64,
    },
}

/// Largest multiplier modulus shown with its own colour; above it, cells
/// have the colour of `MULTIPLIER_CAP` (the colour bar says so).
pub const MULTIPLIER_CAP: f64 = 2.0;

/// Whether a column holds multiplier moduli (`max_nontrivial`,
/// `best_max_nontrivial`, `mult<k>_abs`): those get a diverging scale
/// around 1.
pub fn is_multiplier(column: &str) -> bool {
    column.ends_with("max_nontrivial") || (column.starts_with("mult") && column.ends_with("_abs"))
}

const VIRIDIS: [[u8; 3]; 9] = [
    [68, 1, 84],
    [71, 44, 122],
    [59, 81, 139],
    [44, 113, 142],
    [33, 144, 141],
    [39, 173, 129],
    [92, 200, 99],
    [170, 220, 50],
    [253, 231, 37],
];
// ColorBrewer RdYlBu, reversed: blue below the middle, red above.
const BLUE: [u8; 3] = [49, 54, 149];
const LIGHT_BLUE: [u8; 3] = [116, 173, 209];
const PALE: [u8; 3] = [255, 255, 191];
const ORANGE: [u8; 3] = [244, 109, 67];
const RED: [u8; 3] = [165, 0, 38];

fn lerp(a: [u8; 3], b: [u8; 3], t: f64) -> [u8; 3] {
    let f = |x: u8, y: u8| (f64::from(x) + (f64::from(y) - f64::from(x)) * t).round().clamp(0.0, 255.0) as u8;
    [f(a[0], b[0]), f(a[1], b[1]), f(a[2], b[2])]
}

fn ramp(stops: &[[u8; 3]], t: f64) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (stops.len() - 1) as f64;
    let k = (x.floor() as usize).min(stops.len() - 2);
    lerp(stops[k], stops[k + 1], x - k as f64)
}

impl Scale {
    /// The scale for the values of a colour column: multipliers diverge
    /// around 1 (up to [`MULTIPLIER_CAP`]), the stable fraction runs from 0
    /// to its largest value, anything else over its own range.
    pub fn for_values(column: &str, reduce: Reduce, values: impl Iterator<Item = f64>) -> Scale {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter(|v| v.is_finite()) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if column == BASIN_FRACTION {
            return Scale::Sequential { lo: 0.0, hi: 1.0 };
        }
        if reduce == Reduce::StableFraction {
            // From 0 to the largest fraction (at least 0.05), so that a
            // box where few points are stable still shows where they are.
            return Scale::Sequential { lo: 0.0, hi: if hi.is_finite() { hi.clamp(0.05, 1.0) } else { 1.0 } };
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        if is_multiplier(column) {
            let lo = lo.clamp(0.0, 0.9);
            let hi = hi.clamp(1.1, MULTIPLIER_CAP);
            return Scale::Diverging { lo, mid: 1.0, hi };
        }
        if hi - lo < 1e-12 * lo.abs().max(1.0) {
            return Scale::Sequential { lo: lo - 0.5, hi: hi + 0.5 };
        }
        Scale::Sequential { lo, hi }
    }

    /// The range `[lo, hi]` of the colour bar.
    pub fn range(&self) -> (f64, f64) {
        match *self {
            Scale::Sequential { lo, hi } | Scale::Diverging { lo, hi, .. } => (lo, hi),
        }
    }

    /// The colour of value `v`, RGB.
    pub fn rgb(&self, v: f64) -> [u8; 3] {
        match *self {
            Scale::Sequential { lo, hi } => ramp(&VIRIDIS, (v - lo) / (hi - lo)),
            Scale::Diverging { lo, mid, hi } => {
                if v <= mid {
                    ramp(&[BLUE, LIGHT_BLUE, PALE], (v - lo) / (mid - lo))
                } else {
                    ramp(&[PALE, ORANGE, RED], (v - mid) / (hi - mid))
                }
            }
        }
    }
}

/// Colours of labels other than the named outcomes.
const PALETTE: [[u8; 3]; 20] = [
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
    [214, 39, 40],
    [174, 199, 232],
    [255, 187, 120],
    [196, 156, 148],
    [219, 219, 141],
    [158, 218, 229],
    [197, 176, 213],
    [247, 182, 210],
    [199, 199, 199],
    [99, 121, 57],
    [206, 219, 156],
    [132, 60, 57],
    [231, 150, 156],
    [57, 59, 121],
];

/// The labels that always get the same palette colour, whatever else a
/// picture shows: the model's failure reasons, then the statuses of a
/// point without a gait.
fn known_labels() -> impl Iterator<Item = &'static str> {
    fmch_model::FailureReason::ALL.iter().map(|r| r.name()).chain([
        "exhausted",
        "no_step",
        "invalid_params",
        "internal_error",
        "failed",
    ])
}

/// The colours of the named outcomes: `stable` / `converged` /
/// `survived` (green), `walking` (blue), `unstable` (orange).
fn outcome_color(label: &str) -> Option<[u8; 3]> {
    match label {
        "stable" | "converged" | "survived" => Some([44, 160, 44]),
        "walking" => Some([31, 119, 180]),
        "unstable" => Some([255, 127, 14]),
        _ => None,
    }
}

/// Colours for the labels of one picture: the named outcomes and the
/// known failure reasons have fixed colours (the same in every picture);
/// any other label takes the next palette colour after them, in the
/// order given.
pub fn label_colors(labels: &[String]) -> HashMap<String, [u8; 3]> {
    let known: Vec<&str> = known_labels().collect();
    let mut k = known.len();
    labels
        .iter()
        .map(|l| {
            let c = outcome_color(l).unwrap_or_else(|| match known.iter().position(|n| n == l) {
                Some(i) => PALETTE[i % PALETTE.len()],
                None => {
                    k += 1;
                    PALETTE[(k - 1) % PALETTE.len()]
                }
            });
            (l.clone(), c)
        })
        .collect()
}

// ----------------------------------------------------------------- basins

/// One cell of a basin map: a rectangle of its own size.
#[derive(Debug, Clone, PartialEq)]
pub struct BasinCell {
    /// Centre, first section coordinate.
    pub x: f64,
    /// Centre, second section coordinate.
    pub y: f64,
    /// Width.
    pub dx: f64,
    /// Height.
    pub dy: f64,
    /// Its colour: a label, or a value of a numeric `--color`.
    pub cell: Cell,
}

/// The basin map of one parameter point.
#[derive(Debug, Clone, PartialEq)]
pub struct BasinMap {
    /// The point's `point_id`.
    pub point_id: i64,
    /// The first row of the point (for its parameters in the title).
    pub first_row: usize,
    /// Name of the section coordinate along x (`basin_x_name`).
    pub x_name: String,
    /// Name of the one along y.
    pub y_name: String,
    /// The cells.
    pub cells: Vec<BasinCell>,
    /// The gait's coordinates (`gait_x`, `gait_y`), when known.
    pub gait: Option<(f64, f64)>,
}

impl BasinMap {
    /// Distinct labels with their number of cells, in [`label_order`].
    pub fn labels(&self) -> Vec<(String, usize)> {
        let mut m: BTreeMap<&str, usize> = BTreeMap::new();
        for c in &self.cells {
            if let Cell::Label(l) = &c.cell {
                *m.entry(l.as_str()).or_default() += 1;
            }
        }
        let mut v: Vec<(String, usize)> = m.into_iter().map(|(k, n)| (k.to_string(), n)).collect();
        v.sort_by_key(|a| label_order(&a.0));
        v
    }
}

/// The columns a basin table must have.
pub const BASIN_COLUMNS: [&str; 9] =
    ["point_id", "basin_x_name", "basin_x", "basin_y_name", "basin_y", "cell_dx", "cell_dy", "label", "gait_x"];

/// Whether a frame is a `basin` table (it has `basin_x`).
pub fn is_basin(frame: &Frame) -> bool {
    frame.get("basin_x").is_some()
}

/// One map per parameter point (`point_id`, in increasing order) of the
/// rows `rows`: cells at `(basin_x, basin_y)` of size `cell_dx` x
/// `cell_dy`, coloured by `label` or, with `color`, by that numeric column
/// (cells where it is null keep their label); the gait at `(gait_x,
/// gait_y)`. Rows with a null centre or size are left out.
pub fn basin_maps(frame: &Frame, rows: &[usize], color: Option<&str>) -> Result<Vec<BasinMap>, PlotError> {
    let c = |n: &str| frame.column(n, "a basin map");
    let (id, xn, x, yn, y, dx, dy, label) = (
        c("point_id")?,
        c("basin_x_name")?,
        c("basin_x")?,
        c("basin_y_name")?,
        c("basin_y")?,
        c("cell_dx")?,
        c("cell_dy")?,
        c("label")?,
    );
    let (gx, gy) = (frame.get("gait_x"), frame.get("gait_y"));
    let value = match color {
        Some(n) if n != "label" => {
            let col = frame.column(n, "--color")?;
            if !col.is_numeric() {
                return Err(PlotError::TypeMismatch {
                    what: format!("--color `{n}` of a basin map must be numeric (settled_speed, steps) or `label`"),
                });
            }
            Some(col)
        }
        _ => None,
    };
    let mut by_point: BTreeMap<i64, BasinMap> = BTreeMap::new();
    for &r in rows {
        let Some(pid) = id.num(r) else { continue };
        let pid = pid as i64;
        let (Some(cx), Some(cy), Some(w), Some(h)) = (x.num(r), y.num(r), dx.num(r), dy.num(r)) else { continue };
        let m = by_point.entry(pid).or_insert_with(|| BasinMap {
            point_id: pid,
            first_row: r,
            x_name: xn.label(r).unwrap_or_else(|| "basin_x".into()),
            y_name: yn.label(r).unwrap_or_else(|| "basin_y".into()),
            cells: Vec::new(),
            gait: None,
        });
        if m.gait.is_none()
            && let (Some(a), Some(b)) = (gx.and_then(|g| g.num(r)), gy.and_then(|g| g.num(r)))
        {
            m.gait = Some((a, b));
        }
        let lab = label.label(r).unwrap_or_else(|| "null".into());
        let cell = match value.and_then(|v| v.num(r)) {
            Some(v) => Cell::Value(v),
            None => Cell::Label(lab),
        };
        m.cells.push(BasinCell { x: cx, y: cy, dx: w, dy: h, cell });
    }
    let maps: Vec<BasinMap> = by_point.into_values().collect();
    if maps.is_empty() {
        return Err(PlotError::Empty { why: "no basin cell among the rows selected".into() });
    }
    Ok(maps)
}

/// The name of the derived column [`basin_fraction_frame`] adds.
pub const BASIN_FRACTION: &str = "basin_fraction";

/// Share of the map's area (cells weighted by `dx dy`, so that refined
/// cells count for their size) whose label is `label`, in [0, 1]; `None`
/// for a map without area.
pub fn area_fraction(map: &BasinMap, label: &str) -> Option<f64> {
    let (mut hit, mut total) = (0.0, 0.0);
    for c in &map.cells {
        let a = c.dx * c.dy;
        total += a;
        if matches!(&c.cell, Cell::Label(l) if l == label) {
            hit += a;
        }
    }
    (total > 0.0).then(|| hit / total)
}

/// One row per basin map: `point_id`, the columns `axes` (the values of
/// the map's first row) and [`BASIN_FRACTION`], the area share of `label`
/// (see [`area_fraction`]); the maps must be labelled (made without a
/// numeric colour). A frame [`pivot`] turns into a heatmap of basin
/// fractions over the parameter axes.
pub fn basin_fraction_frame(
    frame: &Frame,
    maps: &[BasinMap],
    axes: &[String],
    label: &str,
) -> Result<Frame, PlotError> {
    let mut out = Frame::new();
    out.push("point_id", Values::I64(maps.iter().map(|m| Some(m.point_id)).collect()))?;
    for a in axes {
        let col = frame.column(a, "--x / --y")?;
        if !col.is_numeric() {
            return Err(PlotError::TypeMismatch {
                what: format!("`{a}` is a {} column: an axis must hold numbers", col.type_name()),
            });
        }
        out.push(a, Values::F64(maps.iter().map(|m| col.num(m.first_row)).collect()))?;
    }
    out.push(BASIN_FRACTION, Values::F64(maps.iter().map(|m| area_fraction(m, label)).collect()))?;
    Ok(out)
}

// ----------------------------------------------------------------- curves

/// One branch of a continuation table.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// The `branch` number (0, then +1 at each fold).
    pub branch: i64,
    /// Points in table order: `(x, y, stable)`.
    pub points: Vec<(f64, f64, bool)>,
}

/// Whether a frame is a continuation table (`fmch continue`): it has
/// `parameter`, `value` and `arclength`.
pub fn is_continuation(frame: &Frame) -> bool {
    ["parameter", "value", "arclength"].iter().all(|c| frame.get(c).is_some())
}

/// The curves of a continuation table: `y` against `x` (default `value`
/// and `max_nontrivial`), one per `branch`, each point marked stable or
/// not by the `stable` column.
pub fn continuation_curves(frame: &Frame, rows: &[usize], x: &str, y: &str) -> Result<Vec<Curve>, PlotError> {
    let xc = frame.column(x, "--x")?;
    let yc = frame.column(y, "--y")?;
    for (c, n, role) in [(xc, x, "--x"), (yc, y, "--y")] {
        if !c.is_numeric() {
            return Err(PlotError::TypeMismatch {
                what: format!("{role} `{n}` is a {} column, not numbers", c.type_name()),
            });
        }
    }
    let stable = frame.get("stable");
    let branch = frame.get("branch");
    let mut curves: Vec<Curve> = Vec::new();
    for &r in rows {
        let (Some(a), Some(b)) = (xc.num(r), yc.num(r)) else { continue };
        let br = branch.and_then(|c| c.num(r)).map_or(0, |v| v as i64);
        let s = stable.and_then(|c| c.label(r)).as_deref() == Some("true");
        match curves.last_mut() {
            Some(c) if c.branch == br => c.points.push((a, b, s)),
            _ => curves.push(Curve { branch: br, points: vec![(a, b, s)] }),
        }
    }
    if curves.is_empty() {
        return Err(PlotError::Empty { why: format!("no row has both `{x}` and `{y}`") });
    }
    Ok(curves)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f64s(v: &[f64]) -> Values {
        Values::F64(v.iter().map(|&x| Some(x)).collect())
    }

    fn strs(v: &[&str]) -> Values {
        Values::Str(v.iter().map(|s| Some(s.to_string())).collect())
    }

    /// A 3 x 2 grid, two rows per cell (z = 0 and z = 1), value = 10 x +
    /// y + 100 z, so that min, max and mean are known by hand.
    fn table() -> Frame {
        let mut f = Frame::new();
        let (mut x, mut y, mut z, mut v) = (vec![], vec![], vec![], vec![]);
        for zz in [0.0, 1.0] {
            for yy in [0.5, 0.7] {
                for xx in [1.0, 2.0, 3.0] {
                    x.push(xx);
                    y.push(yy);
                    z.push(zz);
                    v.push(10.0 * xx + yy + 100.0 * zz);
                }
            }
        }
        f.push("x", f64s(&x)).unwrap();
        f.push("y", f64s(&y)).unwrap();
        f.push("z", f64s(&z)).unwrap();
        f.push("v", f64s(&v)).unwrap();
        f
    }

    fn all(f: &Frame) -> Vec<usize> {
        (0..f.rows()).collect()
    }

    fn spec<'a>(color: &'a str, reduce: Reduce) -> PivotSpec<'a> {
        PivotSpec { x: "x", y: "y", color, reduce, fallback: Some(OUTCOME) }
    }

    #[test]
    fn pivot_puts_every_row_in_its_cell_and_reduces_by_min_max_mean() {
        let f = table();
        let g = pivot(&f, &all(&f), &spec("v", Reduce::Min)).unwrap();
        assert_eq!(g.xs, vec![1.0, 2.0, 3.0]);
        assert_eq!(g.ys, vec![0.5, 0.7]);
        assert_eq!(g.max_rows_per_cell, 2);
        // By hand: min over z is the z = 0 row, 10 x + y.
        for (i, xx) in [1.0, 2.0, 3.0].iter().enumerate() {
            for (j, yy) in [0.5, 0.7].iter().enumerate() {
                assert_eq!(g.cell(i, j), &Cell::Value(10.0 * xx + yy), "cell ({i}, {j})");
            }
        }
        let g = pivot(&f, &all(&f), &spec("v", Reduce::Max)).unwrap();
        assert_eq!(g.cell(2, 1), &Cell::Value(130.7));
        assert_eq!(g.cell(0, 0), &Cell::Value(110.5));
        let g = pivot(&f, &all(&f), &spec("v", Reduce::Mean)).unwrap();
        assert_eq!(g.cell(1, 0), &Cell::Value(70.5));
        let g = pivot(&f, &all(&f), &spec("v", Reduce::First)).unwrap();
        assert_eq!(g.cell(1, 1), &Cell::Value(20.7));
        assert_eq!(reduced_over(&f, &all(&f), &["x", "y", "z"]).last(), Some(&("z".to_string(), 2)));
    }

    #[test]
    fn where_selects_rows_and_a_fixed_axis_leaves_one_row_per_cell() {
        let f = table();
        let rows = select(&f, &parse_where("z = 1 and x <= 2").unwrap()).unwrap();
        // z = 1 is rows 6..12; x <= 2 keeps x = 1, 2 of both y: 4 rows.
        assert_eq!(rows, vec![6, 7, 9, 10]);
        let g = pivot(&f, &rows, &spec("v", Reduce::Min)).unwrap();
        assert_eq!(g.xs, vec![1.0, 2.0]);
        assert_eq!(g.max_rows_per_cell, 1);
        assert_eq!(g.cell(1, 1), &Cell::Value(120.7));
        // Tolerance: 0.1 + 0.2 equals 0.3.
        let mut h = Frame::new();
        h.push("s", f64s(&[0.1 + 0.2, 0.4])).unwrap();
        assert_eq!(select(&h, &parse_where("s = 0.3").unwrap()).unwrap(), vec![0]);
        assert_eq!(select(&h, &parse_where("s > 0.3").unwrap()).unwrap(), vec![1]);
        assert_eq!(select(&h, &parse_where("s != 0.3").unwrap()).unwrap(), vec![1]);
        assert_eq!(select(&h, &parse_where("s < 0.3").unwrap()).unwrap(), Vec::<usize>::new());
        assert_eq!(select(&h, &parse_where("").unwrap()).unwrap(), vec![0, 1]);
    }

    #[test]
    fn where_parses_words_quotes_booleans_and_refuses_the_rest() {
        let c = parse_where("hip = fmch AND speed >= 1 and stable = true and reason != 'a b'").unwrap();
        assert_eq!(c.len(), 4);
        assert_eq!(c[0], Condition { column: "hip".into(), op: Op::Eq, value: Literal::Text("fmch".into()) });
        assert_eq!(c[1], Condition { column: "speed".into(), op: Op::Ge, value: Literal::Num(1.0) });
        assert_eq!(c[2].value, Literal::Bool(true));
        assert_eq!(c[3].value, Literal::Text("a b".into()));
        for bad in [
            "speed",
            "speed =",
            "speed = 1 or mu = 0.3",
            "speed = 1 mu = 0.3",
            "(speed = 1)",
            "speed ~ 1",
            "speed = 1 and",
            "1 = speed",
            "speed = 'x",
            "speed ! 1",
        ] {
            let e = parse_where(bad).unwrap_err();
            let msg = e.to_string();
            assert!(matches!(e, PlotError::BadWhere { .. }), "{bad}: {msg}");
            assert!(msg.contains("accepted: conditions `NAME OP VALUE` joined by `and`"), "{bad}: {msg}");
        }
    }

    #[test]
    fn where_refuses_unknown_columns_and_mismatched_types() {
        let mut f = table();
        f.push("hip", strs(&["fmch"; 12])).unwrap();
        let e = select(&f, &parse_where("speed = 1").unwrap()).unwrap_err();
        assert_eq!(e.to_string(), "unknown column `speed` for --where; available: x, y, z, v, hip");
        let e = select(&f, &parse_where("x = fmch").unwrap()).unwrap_err();
        assert!(e.to_string().contains("holds numbers"), "{e}");
        let e = select(&f, &parse_where("hip < 3").unwrap()).unwrap_err();
        assert!(e.to_string().contains("only = and != compare it"), "{e}");
        assert_eq!(select(&f, &parse_where("hip = linear").unwrap()).unwrap(), Vec::<usize>::new());
    }

    /// Points of a fixed-points sweep: a gait with its multiplier, or none
    /// and a failure reason.
    fn points() -> Frame {
        let mut f = Frame::new();
        // x = 1: two stable points (0.9, 0.8); x = 2: one unstable (1.3)
        // and one without a gait (flight); x = 3: two without (flight,
        // fell, fell in a third row).
        f.push("x", f64s(&[1.0, 1.0, 2.0, 2.0, 3.0, 3.0, 3.0])).unwrap();
        f.push("y", f64s(&[0.0; 7])).unwrap();
        f.push(
            "status",
            strs(&["converged", "converged", "converged", "exhausted", "exhausted", "no_step", "no_step"]),
        )
        .unwrap();
        f.push("stable", Values::Bool(vec![Some(true), Some(true), Some(false), None, None, None, None])).unwrap();
        f.push("best_max_nontrivial", Values::F64(vec![Some(0.9), Some(0.8), Some(1.3), None, None, None, None]))
            .unwrap();
        let reason = vec![None, None, None, Some("flight"), Some("flight"), Some("fell"), Some("fell")];
        f.push("failure_reason", Values::Str(reason.into_iter().map(|s| s.map(str::to_string)).collect())).unwrap();
        add_outcome(&mut f).unwrap();
        f
    }

    #[test]
    fn failures_keep_their_reason_and_the_stable_fraction_counts_points() {
        let f = points();
        let Values::Str(o) = f.get(OUTCOME).unwrap() else { panic!() };
        assert_eq!(o[0].as_deref(), Some("stable"));
        assert_eq!(o[2].as_deref(), Some("unstable"));
        assert_eq!(o[3].as_deref(), Some("flight"));
        let g = pivot(&f, &all(&f), &spec("best_max_nontrivial", Reduce::Min)).unwrap();
        assert_eq!(g.cells, vec![Cell::Value(0.8), Cell::Value(1.3), Cell::Label("fell".into())]);
        assert_eq!(g.labels(), vec![("fell".to_string(), 1)]);
        let g = pivot(&f, &all(&f), &spec("ignored", Reduce::StableFraction)).unwrap();
        assert_eq!(g.cells, vec![Cell::Value(1.0), Cell::Value(0.0), Cell::Label("fell".into())]);
        let g = pivot(&f, &all(&f), &spec(OUTCOME, Reduce::Mode)).unwrap();
        // x = 2: unstable and flight once each: the tie goes to the gait
        // (label_order); x = 3: fell twice, flight once.
        assert_eq!(
            g.cells,
            vec![Cell::Label("stable".into()), Cell::Label("unstable".into()), Cell::Label("fell".into())]
        );
        assert_eq!(g.labels().first().map(|l| l.0.as_str()), Some("stable"));
        let e = pivot(&f, &all(&f), &spec(OUTCOME, Reduce::Min)).unwrap_err();
        assert!(e.to_string().contains("needs a numeric colour column"), "{e}");
        let e = pivot(&f, &all(&f), &spec("best_max_nontrivial", Reduce::Mode)).unwrap_err();
        assert!(e.to_string().contains("mode is for label columns"), "{e}");
    }

    #[test]
    fn pivot_refuses_unknown_and_text_axes_and_an_empty_selection() {
        let mut f = table();
        f.push("hip", strs(&["fmch"; 12])).unwrap();
        let e = pivot(&f, &all(&f), &PivotSpec { x: "speed", ..spec("v", Reduce::Min) }).unwrap_err();
        assert!(e.to_string().starts_with("unknown column `speed` for --x; available: x, y, z, v, hip"), "{e}");
        let e = pivot(&f, &all(&f), &spec("nope", Reduce::Min)).unwrap_err();
        assert!(e.to_string().contains("for --color"), "{e}");
        let e = pivot(&f, &all(&f), &PivotSpec { y: "hip", ..spec("v", Reduce::Min) }).unwrap_err();
        assert!(e.to_string().contains("an axis must hold numbers"), "{e}");
        let e = pivot(&f, &[], &spec("v", Reduce::Min)).unwrap_err();
        assert!(matches!(e, PlotError::Empty { .. }), "{e}");
    }

    #[test]
    fn scales_diverge_at_one_for_multipliers() {
        let s = Scale::for_values("best_max_nontrivial", Reduce::Min, [0.5, 1.2, 7.0].into_iter());
        assert_eq!(s, Scale::Diverging { lo: 0.5, mid: 1.0, hi: MULTIPLIER_CAP });
        assert_eq!(s.rgb(1.0), PALE);
        assert_eq!(s.rgb(0.5), BLUE);
        assert_eq!(s.rgb(50.0), RED);
        let s = Scale::for_values("steps", Reduce::Min, [3.0, 5.0].into_iter());
        assert_eq!(s, Scale::Sequential { lo: 3.0, hi: 5.0 });
        assert_eq!(s.rgb(3.0), VIRIDIS[0]);
        assert_eq!(s.rgb(5.0), VIRIDIS[8]);
        assert_eq!(s.rgb(4.0), VIRIDIS[4]);
        assert_eq!(Scale::for_values("v", Reduce::StableFraction, [0.2, 0.0].into_iter()).range(), (0.0, 0.2));
        assert_eq!(Scale::for_values("v", Reduce::StableFraction, [0.0].into_iter()).range(), (0.0, 0.05));
        assert_eq!(Scale::for_values("v", Reduce::Min, [2.0].into_iter()).range(), (1.5, 2.5));
        // Failure reasons keep their colour whatever else is shown.
        let a = label_colors(&["stable".into(), "fell".into(), "flight".into()]);
        let b = label_colors(&["flight".into(), "mystery".into()]);
        assert_eq!(a["flight"], b["flight"]);
        assert_ne!(a["fell"], a["flight"]);
        assert_eq!(a["stable"], [44, 160, 44]);
        assert_eq!(b["mystery"], PALETTE[known_labels().count() % PALETTE.len()]);
    }

    #[test]
    fn basin_maps_group_cells_by_point_and_keep_their_own_size() {
        let mut f = Frame::new();
        f.push("point_id", Values::I64(vec![Some(4), Some(4), Some(4), Some(9)])).unwrap();
        f.push("basin_x_name", strs(&["phi"; 4])).unwrap();
        f.push("basin_y_name", strs(&["dphi"; 4])).unwrap();
        f.push("basin_x", f64s(&[1.5, 1.6, 1.65, 1.5])).unwrap();
        f.push("basin_y", f64s(&[0.0, 0.0, 0.05, 0.0])).unwrap();
        f.push("cell_dx", f64s(&[0.1, 0.1, 0.05, 0.1])).unwrap();
        f.push("cell_dy", f64s(&[0.1, 0.1, 0.05, 0.1])).unwrap();
        f.push("label", strs(&["converged", "fall_hip_ground", "walking", "converged"])).unwrap();
        f.push("settled_speed", Values::F64(vec![Some(1.0), None, None, Some(1.1)])).unwrap();
        f.push("gait_x", f64s(&[1.57; 4])).unwrap();
        f.push("gait_y", f64s(&[0.02; 4])).unwrap();
        let maps = basin_maps(&f, &all(&f), None).unwrap();
        assert_eq!(maps.len(), 2);
        assert_eq!((maps[0].point_id, maps[1].point_id), (4, 9));
        assert_eq!(maps[0].cells.len(), 3);
        assert_eq!(maps[0].cells[2].dx, 0.05);
        assert_eq!(maps[0].gait, Some((1.57, 0.02)));
        assert_eq!(maps[0].x_name, "phi");
        let l = maps[0].labels();
        assert_eq!(l.iter().map(|x| x.0.as_str()).collect::<Vec<_>>(), ["converged", "walking", "fall_hip_ground"]);
        let maps = basin_maps(&f, &all(&f), Some("settled_speed")).unwrap();
        assert_eq!(maps[0].cells[0].cell, Cell::Value(1.0));
        assert_eq!(maps[0].cells[1].cell, Cell::Label("fall_hip_ground".into()));
        assert!(basin_maps(&f, &all(&f), Some("label")).is_ok());
        assert!(basin_maps(&f, &all(&f), Some("basin_x_name")).is_err());
        assert!(matches!(basin_maps(&f, &[], None), Err(PlotError::Empty { .. })));
    }

    #[test]
    fn basin_fractions_weigh_cells_by_their_area() {
        // Point 4: cells of area 0.01, 0.01 and 0.0025 (a refined one);
        // converged: 0.01 of 0.0225 = 4/9.
        let mut f = Frame::new();
        f.push("point_id", Values::I64(vec![Some(4), Some(4), Some(4), Some(9)])).unwrap();
        f.push("mu", f64s(&[0.3, 0.3, 0.3, 0.4])).unwrap();
        f.push("basin_x_name", strs(&["phi"; 4])).unwrap();
        f.push("basin_y_name", strs(&["dphi"; 4])).unwrap();
        f.push("basin_x", f64s(&[1.5, 1.6, 1.65, 1.5])).unwrap();
        f.push("basin_y", f64s(&[0.0, 0.0, 0.05, 0.0])).unwrap();
        f.push("cell_dx", f64s(&[0.1, 0.1, 0.05, 0.1])).unwrap();
        f.push("cell_dy", f64s(&[0.1, 0.1, 0.05, 0.1])).unwrap();
        f.push("label", strs(&["converged", "fell", "walking", "fell"])).unwrap();
        let maps = basin_maps(&f, &all(&f), None).unwrap();
        assert!((area_fraction(&maps[0], "converged").unwrap() - 4.0 / 9.0).abs() < 1e-12);
        assert!((area_fraction(&maps[0], "walking").unwrap() - 1.0 / 9.0).abs() < 1e-12);
        assert_eq!(area_fraction(&maps[1], "converged"), Some(0.0));
        let g = basin_fraction_frame(&f, &maps, &["mu".to_string()], "converged").unwrap();
        assert_eq!(g.get("mu"), Some(&f64s(&[0.3, 0.4])));
        let Some(Values::F64(v)) = g.get(BASIN_FRACTION) else { panic!() };
        assert!((v[0].unwrap() - 4.0 / 9.0).abs() < 1e-12 && v[1] == Some(0.0));
        assert!(basin_fraction_frame(&f, &maps, &["label".to_string()], "converged").is_err());
        assert!(basin_fraction_frame(&f, &maps, &["nope".to_string()], "converged").is_err());
    }

    #[test]
    fn continuation_curves_split_at_branches() {
        let mut f = Frame::new();
        f.push("value", f64s(&[0.8, 0.9, 1.0, 1.0, 0.95])).unwrap();
        f.push("max_nontrivial", f64s(&[0.9, 0.95, 1.05, 1.2, 1.3])).unwrap();
        f.push("stable", Values::Bool(vec![Some(true), Some(true), Some(false), Some(false), Some(false)])).unwrap();
        f.push("branch", Values::I64(vec![Some(0), Some(0), Some(0), Some(1), Some(1)])).unwrap();
        let c = continuation_curves(&f, &all(&f), "value", "max_nontrivial").unwrap();
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].points, vec![(0.8, 0.9, true), (0.9, 0.95, true), (1.0, 1.05, false)]);
        assert_eq!(c[1].branch, 1);
        assert!(continuation_curves(&f, &all(&f), "value", "nope").is_err());
    }

    #[test]
    fn spec_text_gives_axes_in_order_and_the_analysis() {
        let t = "name = \"a\"\nanalysis = \"basin\"\n[[axis]]\nname = \"mu\"\nvalues = [1]\n[[axis]]\nname = \"c\"\nvalues = [1, 2]\n";
        assert_eq!(spec_axes(t), vec!["mu".to_string(), "c".to_string()]);
        assert_eq!(spec_analysis(t).as_deref(), Some("basin"));
        let f = table();
        let axes = vec!["z".to_string(), "x".to_string(), "y".to_string(), "nope".to_string()];
        assert_eq!(varying_axes(&f, &[0, 1, 2], &axes), vec!["x".to_string()]);
    }
}
