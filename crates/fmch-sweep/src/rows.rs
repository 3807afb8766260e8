//! Typed rows: a table declared once as a struct, with
//! [`row_struct!`](crate::row_struct) generating its Arrow schema and the
//! column builders from the same field list.
//!
//! ```
//! use fmch_sweep::row_struct;
//! use fmch_sweep::rows::{Row, RowBuilder};
//!
//! row_struct! {
//!     /// One sample.
//!     #[derive(Debug, Clone, PartialEq)]
//!     pub struct Sample {
//!         /// Time since the start.
//!         pub t: f64 [unit "s"],
//!         /// Step number, from 0 (stored as i64).
//!         pub step: u64 [unit "-"],
//!         /// Failure reason, null when none.
//!         pub failure: Option<String> [unit "-"],
//!     }
//! }
//!
//! let mut b = RowBuilder::<Sample>::with_capacity(2);
//! b.push(&Sample { t: 0.5, step: 0, failure: None });
//! b.push(&Sample { t: 1.0, step: 1, failure: Some("fell".into()) });
//! let batch = b.finish()?;
//! assert_eq!(batch.schema(), Sample::schema());
//! assert_eq!(batch.schema().field(0).metadata()["unit"], "s");
//! assert_eq!(batch.column(2).null_count(), 1);
//! # Ok::<(), arrow_schema::ArrowError>(())
//! ```
//!
//! Every column comes from a field and every field is appended to its own
//! column, in declaration order: a column cannot be skipped, swapped or
//! given a value of another type without the compiler seeing it. Field
//! types map to Arrow as [`Cell`] says (unsigned integers are stored as
//! `Int64`, saturating; `Option<T>` is a nullable column of `T`).
//!
//! A field's doc comment is the column's meaning ([`Row::columns`], the
//! form of the README tables and `_schema.json`); `[unit "..."]` after its
//! type is its unit (`"-"` when it has none), written to the Arrow field
//! metadata `unit` as in the sweep tables. The unit is required: every
//! column of every table the tool writes says its unit the same way.
//!
//! Rows go to Arrow through a [`RowBuilder`], or cell by cell into a
//! [`TableBuilder`] after columns the struct does not hold ([`Row::put`]).
//! Both write a float that is not finite (NaN, an infinity) as null, as
//! every sweep table does: a table holds no NaN, so SQL aggregates skip a
//! missing value instead of returning NaN. A float that may not be finite
//! must therefore be an `Option<f64>` field; in a plain `f64` field (a
//! non-nullable column) such a value makes the batch an error that names
//! the column ([`RowBuilder::finish`]), never a NaN in the file.

use crate::table::{Column, Kind, TableBuilder};
#[doc(no_inline)]
pub use arrow_array::ArrayRef;
use arrow_array::RecordBatch;
use arrow_array::builder::{ArrayBuilder, BooleanBuilder, Float64Builder, Int64Builder, StringBuilder};
use arrow_schema::{ArrowError, Field, Schema, SchemaRef};
use std::collections::HashMap;
use std::sync::Arc;

/// One column of a row struct, as [`row_struct!`](crate::row_struct) declares it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RowField {
    /// Column name: the field's name.
    pub name: &'static str,
    /// Value type.
    pub kind: Kind,
    /// Whether it may be null (an `Option` field).
    pub nullable: bool,
    /// Unit (`-` when it has none).
    pub unit: &'static str,
    /// Meaning: the field's doc comment.
    pub doc: &'static str,
}

/// A table row declared with [`row_struct!`](crate::row_struct)
/// (implement it with the macro, not by hand).
pub trait Row: Sized {
    /// The column builders, one per field in order (a tuple).
    type Builders;
    /// The columns, in order.
    const FIELDS: &'static [RowField];

    /// Empty column builders with room for `rows` rows.
    fn builders(rows: usize) -> Self::Builders;
    /// Appends every field of the row to its column.
    fn append(&self, builders: &mut Self::Builders);
    /// The columns built so far, in order; the builders are left empty.
    fn finish(builders: &mut Self::Builders) -> Vec<ArrayRef>;
    /// Writes every field, in order, as the next cells of `t` (whose
    /// columns must continue with [`Row::columns`]).
    fn put(&self, t: &mut TableBuilder);

    /// The columns with unit and meaning, for the README tables and
    /// `_schema.json`.
    fn columns() -> Vec<Column> {
        Self::FIELDS
            .iter()
            .map(|f| Column {
                name: f.name.to_string(),
                kind: f.kind,
                nullable: f.nullable,
                unit: f.unit,
                doc: f.doc.trim(),
            })
            .collect()
    }

    /// The Arrow schema: per field its name, type and nullability, and the
    /// metadata `unit`.
    fn schema() -> SchemaRef {
        let fields: Vec<Field> = Self::FIELDS
            .iter()
            .map(|f| {
                Field::new(f.name, f.kind.data_type(), f.nullable)
                    .with_metadata(HashMap::from([("unit".to_string(), f.unit.to_string())]))
            })
            .collect();
        Arc::new(Schema::new(fields))
    }

    /// The rows as one record batch.
    fn to_record_batch(rows: &[Self]) -> Result<RecordBatch, ArrowError> {
        let mut b = RowBuilder::<Self>::with_capacity(rows.len());
        for r in rows {
            b.push(r);
        }
        b.finish()
    }
}

/// Builds record batches of a [`Row`] type row by row.
pub struct RowBuilder<R: Row> {
    builders: R::Builders,
    schema: SchemaRef,
    rows: usize,
}

impl<R: Row> RowBuilder<R> {
    /// An empty batch with room for `rows` rows.
    pub fn with_capacity(rows: usize) -> Self {
        Self { builders: R::builders(rows), schema: R::schema(), rows: 0 }
    }
    /// Appends a row.
    pub fn push(&mut self, row: &R) {
        row.append(&mut self.builders);
        self.rows += 1;
    }
    /// Rows since the last [`RowBuilder::finish`].
    pub fn len(&self) -> usize {
        self.rows
    }
    /// No rows since the last [`RowBuilder::finish`].
    pub fn is_empty(&self) -> bool {
        self.rows == 0
    }
    /// The rows so far as a record batch with [`Row::schema`]; the builder
    /// starts again empty. A float that is not finite is null (module docs):
    /// in a non-nullable column that is an error naming the column.
    pub fn finish(&mut self) -> Result<RecordBatch, ArrowError> {
        self.rows = 0;
        RecordBatch::try_new(self.schema.clone(), R::finish(&mut self.builders))
    }
}

/// The column builder of a [`Cell`] type.
pub trait CellBuilder {
    /// An empty builder with room for `rows` values.
    fn with_capacity(rows: usize) -> Self;
    /// The values so far as an array; the builder is left empty.
    fn finish_array(&mut self) -> ArrayRef;
}

macro_rules! cell_builder {
    ($($b:ty => $new:expr),* $(,)?) => {$(
        impl CellBuilder for $b {
            fn with_capacity(rows: usize) -> Self {
                ($new)(rows)
            }
            fn finish_array(&mut self) -> ArrayRef {
                ArrayBuilder::finish(self)
            }
        }
    )*};
}

cell_builder! {
    Float64Builder => Float64Builder::with_capacity,
    Int64Builder => Int64Builder::with_capacity,
    BooleanBuilder => BooleanBuilder::with_capacity,
    StringBuilder => |rows: usize| StringBuilder::with_capacity(rows, 16 * rows),
}

/// A column value type: a [`Cell`] itself (a non-nullable column) and as
/// `Option<Self>` (nullable).
pub trait Scalar {
    /// Column type.
    const KIND: Kind;
    /// The Arrow builder of the column.
    type Builder: CellBuilder;
    /// Appends the value, or a null, to its column.
    fn append_to(v: Option<&Self>, b: &mut Self::Builder);
    /// Writes the value, or a null, as cell `name` of `t`.
    fn put_to(v: Option<&Self>, t: &mut TableBuilder, name: &str);
}

fn saturating_i64(x: u64) -> i64 {
    i64::try_from(x).unwrap_or(i64::MAX)
}

/// A float; one that is not finite is written as null (module docs).
impl Scalar for f64 {
    const KIND: Kind = Kind::F64;
    type Builder = Float64Builder;
    fn append_to(v: Option<&Self>, b: &mut Float64Builder) {
        b.append_option(v.copied().filter(|x| x.is_finite()));
    }
    fn put_to(v: Option<&Self>, t: &mut TableBuilder, name: &str) {
        t.f64(name, v.copied());
    }
}

/// An integer.
impl Scalar for i64 {
    const KIND: Kind = Kind::I64;
    type Builder = Int64Builder;
    fn append_to(v: Option<&Self>, b: &mut Int64Builder) {
        b.append_option(v.copied());
    }
    fn put_to(v: Option<&Self>, t: &mut TableBuilder, name: &str) {
        t.i64(name, v.copied());
    }
}

/// A count, stored as i64 (saturating).
impl Scalar for u64 {
    const KIND: Kind = Kind::I64;
    type Builder = Int64Builder;
    fn append_to(v: Option<&Self>, b: &mut Int64Builder) {
        b.append_option(v.map(|&x| saturating_i64(x)));
    }
    fn put_to(v: Option<&Self>, t: &mut TableBuilder, name: &str) {
        t.count(name, v.copied());
    }
}

/// A count, stored as i64 (saturating).
impl Scalar for usize {
    const KIND: Kind = Kind::I64;
    type Builder = Int64Builder;
    fn append_to(v: Option<&Self>, b: &mut Int64Builder) {
        b.append_option(v.map(|&x| saturating_i64(x as u64)));
    }
    fn put_to(v: Option<&Self>, t: &mut TableBuilder, name: &str) {
        t.count(name, v.map(|&x| x as u64));
    }
}

/// A small count, stored as i64.
impl Scalar for u32 {
    const KIND: Kind = Kind::I64;
    type Builder = Int64Builder;
    fn append_to(v: Option<&Self>, b: &mut Int64Builder) {
        b.append_option(v.map(|&x| i64::from(x)));
    }
    fn put_to(v: Option<&Self>, t: &mut TableBuilder, name: &str) {
        t.i64(name, v.map(|&x| i64::from(x)));
    }
}

/// A boolean.
impl Scalar for bool {
    const KIND: Kind = Kind::Bool;
    type Builder = BooleanBuilder;
    fn append_to(v: Option<&Self>, b: &mut BooleanBuilder) {
        b.append_option(v.copied());
    }
    fn put_to(v: Option<&Self>, t: &mut TableBuilder, name: &str) {
        t.bool(name, v.copied());
    }
}

/// Text.
impl Scalar for String {
    const KIND: Kind = Kind::Str;
    type Builder = StringBuilder;
    fn append_to(v: Option<&Self>, b: &mut StringBuilder) {
        b.append_option(v);
    }
    fn put_to(v: Option<&Self>, t: &mut TableBuilder, name: &str) {
        t.str(name, v.map(String::as_str));
    }
}

/// Text known when compiling (names of enums).
impl Scalar for &'static str {
    const KIND: Kind = Kind::Str;
    type Builder = StringBuilder;
    fn append_to(v: Option<&Self>, b: &mut StringBuilder) {
        b.append_option(v.copied());
    }
    fn put_to(v: Option<&Self>, t: &mut TableBuilder, name: &str) {
        t.str(name, v.copied());
    }
}

/// A field type of a row struct: a [`Scalar`] (non-nullable column) or
/// an `Option` of one (nullable).
pub trait Cell {
    /// Column type.
    const KIND: Kind;
    /// Whether the column is nullable (`Option<T>`).
    const NULLABLE: bool;
    /// The Arrow builder of the column.
    type Builder: CellBuilder;
    /// Appends the value to its column.
    fn append(&self, b: &mut Self::Builder);
    /// Writes the value as cell `name` of `t`.
    fn put(&self, t: &mut TableBuilder, name: &str);
}

impl<T: Scalar> Cell for T {
    const KIND: Kind = T::KIND;
    const NULLABLE: bool = false;
    type Builder = T::Builder;
    fn append(&self, b: &mut T::Builder) {
        T::append_to(Some(self), b);
    }
    fn put(&self, t: &mut TableBuilder, name: &str) {
        T::put_to(Some(self), t, name);
    }
}

impl<T: Scalar> Cell for Option<T> {
    const KIND: Kind = T::KIND;
    const NULLABLE: bool = true;
    type Builder = T::Builder;
    fn append(&self, b: &mut T::Builder) {
        T::append_to(self.as_ref(), b);
    }
    fn put(&self, t: &mut TableBuilder, name: &str) {
        T::put_to(self.as_ref(), t, name);
    }
}

/// Declares a table row: a struct whose fields are the table's columns, in
/// order, and its [`Row`] implementation (Arrow schema, column builders,
/// [`TableBuilder`] cells). See the [module docs](crate::rows).
///
/// Field syntax: `/// meaning` doc comments, then `[pub] name: Type`
/// followed by its unit, `[unit "m/s"]` (`[unit "-"]` for none). Types: [`Cell`]s, i.e. the
/// [`Scalar`]s `f64`, `i64`, `u64`, `usize`, `u32`, `bool`, `String`,
/// `&'static str` and their `Option`s.
#[macro_export]
macro_rules! row_struct {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            $(
                $(#[doc = $doc:literal])*
                $fvis:vis $field:ident : $ty:ty [unit $unit:literal]
            ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        $vis struct $name {
            $(
                $(#[doc = $doc])*
                $fvis $field: $ty,
            )+
        }

        impl $crate::rows::Row for $name {
            type Builders = ($(<$ty as $crate::rows::Cell>::Builder,)+);
            const FIELDS: &'static [$crate::rows::RowField] = &[$(
                $crate::rows::RowField {
                    name: ::core::stringify!($field),
                    kind: <$ty as $crate::rows::Cell>::KIND,
                    nullable: <$ty as $crate::rows::Cell>::NULLABLE,
                    unit: $unit,
                    doc: ::core::concat!($($doc),*),
                },
            )+];

            fn builders(rows: usize) -> Self::Builders {
                ($(<<$ty as $crate::rows::Cell>::Builder as $crate::rows::CellBuilder>::with_capacity(rows),)+)
            }
            fn append(&self, builders: &mut Self::Builders) {
                let ($($field,)+) = builders;
                $($crate::rows::Cell::append(&self.$field, $field);)+
            }
            fn finish(builders: &mut Self::Builders) -> ::std::vec::Vec<$crate::rows::ArrayRef> {
                let ($($field,)+) = builders;
                ::std::vec![$($crate::rows::CellBuilder::finish_array($field),)+]
            }
            fn put(&self, table: &mut $crate::table::TableBuilder) {
                $($crate::rows::Cell::put(&self.$field, table, ::core::stringify!($field));)+
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow_array::{Array, BooleanArray, Float64Array, Int64Array, StringArray};
    use arrow_schema::DataType;

    crate::row_struct! {
        /// Every supported type.
        #[derive(Debug, Clone, PartialEq)]
        struct All {
            /// A float
            /// over two lines.
            a: f64 [unit "m/s"],
            b: Option<f64> [unit "rad"],
            c: i64 [unit "-"],
            d: Option<i64> [unit "-"],
            e: u64 [unit "-"],
            f: Option<u64> [unit "-"],
            g: usize [unit "-"],
            h: Option<usize> [unit "-"],
            i: u32 [unit "-"],
            j: Option<u32> [unit "-"],
            k: bool [unit "-"],
            l: Option<bool> [unit "-"],
            /// A name.
            m: String [unit "-"],
            n: Option<String> [unit "-"],
            o: &'static str [unit "-"],
            p: Option<&'static str> [unit "-"],
        }
    }

    fn row(x: f64) -> All {
        All {
            a: x,
            b: None,
            c: -3,
            d: Some(4),
            e: u64::MAX,
            f: None,
            g: 7,
            h: Some(8),
            i: 9,
            j: None,
            k: true,
            l: Some(false),
            m: "em".into(),
            n: None,
            o: "oh",
            p: Some("pe"),
        }
    }

    #[test]
    fn fields_are_declared_in_order_with_types_units_and_docs() {
        let names: Vec<&str> = All::FIELDS.iter().map(|f| f.name).collect();
        assert_eq!(names, ["a", "b", "c", "d", "e", "f", "g", "h", "i", "j", "k", "l", "m", "n", "o", "p"]);
        let s = All::schema();
        let types: Vec<(DataType, bool)> =
            s.fields().iter().map(|f| (f.data_type().clone(), f.is_nullable())).collect();
        use DataType::*;
        let want = [Float64, Int64, Int64, Int64, Int64, Boolean, Utf8, Utf8];
        for (k, (t, nullable)) in types.iter().enumerate() {
            assert_eq!((t, *nullable), (&want[k / 2], k % 2 == 1), "column {}", names[k]);
        }
        assert_eq!(s.field(0).metadata()["unit"], "m/s");
        assert_eq!(s.field(1).metadata()["unit"], "rad");
        assert_eq!(s.field(2).metadata()["unit"], "-");
        let c = All::columns();
        assert_eq!((c[0].unit, c[0].doc, c[2].unit, c[2].doc), ("m/s", "A float over two lines.", "-", ""));
        assert_eq!(c[12].doc, "A name.");
    }

    #[test]
    fn batches_hold_every_field_in_its_column() {
        let mut b = RowBuilder::<All>::with_capacity(1);
        b.push(&All { b: Some(f64::NAN), ..row(-1.0) });
        b.push(&All { b: Some(f64::NEG_INFINITY), ..row(2.5) });
        assert_eq!(b.len(), 2);
        let batch = b.finish().unwrap();
        assert!(b.is_empty());
        assert_eq!(batch.schema(), All::schema());
        assert_eq!(batch.num_rows(), 2);
        let f = |k: usize| batch.column(k).as_any().downcast_ref::<Float64Array>().unwrap().clone();
        let i = |k: usize| batch.column(k).as_any().downcast_ref::<Int64Array>().unwrap().clone();
        assert_eq!((f(0).value(0), f(0).value(1), f(0).null_count()), (-1.0, 2.5, 0));
        // NaN and infinities are null in a nullable column.
        assert_eq!(f(1).null_count(), 2);
        assert_eq!((i(2).value(1), i(3).value(1), i(4).value(1)), (-3, 4, i64::MAX));
        assert_eq!((i(5).null_count(), i(6).value(0), i(7).value(0), i(8).value(0)), (2, 7, 8, 9));
        assert_eq!(i(9).null_count(), 2);
        let bools = |k: usize| batch.column(k).as_any().downcast_ref::<BooleanArray>().unwrap().clone();
        assert!(bools(10).value(0) && !bools(11).value(0));
        let s = |k: usize| batch.column(k).as_any().downcast_ref::<StringArray>().unwrap().clone();
        assert_eq!((s(12).value(0), s(13).null_count(), s(14).value(1), s(15).value(1)), ("em", 2, "oh", "pe"));
        // The builder starts again after finish.
        b.push(&row(1.0));
        assert_eq!(b.finish().unwrap().num_rows(), 1);
        assert_eq!(All::to_record_batch(&[All { b: None, ..row(2.5) }]).unwrap(), batch.slice(1, 1));
        // ... and an error naming the column in a non-nullable one.
        b.push(&row(f64::NAN));
        let e = b.finish().unwrap_err().to_string();
        assert!(e.contains("'a'") && e.contains("non-nullable"), "{e}");
        b.push(&row(f64::INFINITY));
        assert!(b.finish().is_err());
    }

    #[test]
    fn cells_go_to_a_table_builder_by_name() {
        let mut cols =
            vec![crate::table::Column { name: "before".into(), kind: Kind::I64, nullable: false, unit: "-", doc: "" }];
        cols.extend(All::columns());
        let mut t = TableBuilder::new(cols);
        t.i64("before", 1);
        let r = All { b: Some(f64::INFINITY), ..row(1.5) };
        r.put(&mut t);
        t.end_row();
        let batch = t.finish().unwrap();
        assert_eq!(batch.num_columns(), 17);
        assert_eq!(batch.column(1).as_any().downcast_ref::<Float64Array>().unwrap().value(0), 1.5);
        // Non-finite floats are null in a TableBuilder.
        assert_eq!(batch.column(2).null_count(), 1);
        // ... which a non-nullable column refuses.
        let mut t = TableBuilder::new(All::columns());
        row(f64::NAN).put(&mut t);
        t.end_row();
        assert!(t.finish().is_err());
        // A row put where the table has other columns is an error.
        let mut t = TableBuilder::new(All::columns());
        t.i64("before", 1);
        row(1.0).put(&mut t);
        t.end_row();
        assert!(t.finish().is_err());
    }
}
