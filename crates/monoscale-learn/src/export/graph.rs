//! A small builder of ONNX graphs: nodes appended in execution order, weights as
//! initializers, fresh value names, and the finished [`ModelProto`] with the opset it uses.

use super::proto::{
    AttributeProto, AttributeType, DATA_TYPE_FLOAT, DATA_TYPE_INT64, DimensionProto, GraphProto,
    ModelProto, NodeProto, OperatorSetIdProto, TensorProto, TensorShapeProto, TensorTypeProto,
    TypeProto, ValueInfoProto,
};

/// The standard (`ai.onnx`) operator-set version the graphs are written for.
pub const OPSET: i64 = 17;
/// The IR version that goes with [`OPSET`] (ONNX 1.12: IR 8, opset 17).
pub const IR_VERSION: i64 = 8;
/// The name of the free batch axis of every input and output.
pub const BATCH_AXIS: &str = "N";

/// One axis of a declared input or output: the free batch axis or a fixed size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// The batch, chosen by the caller ([`BATCH_AXIS`]).
    Batch,
    /// A fixed size.
    Fixed(usize),
}

/// A graph input or output: its name, `float32` shape and what it holds.
#[derive(Debug, Clone)]
pub struct Port {
    /// The value's name in the graph.
    pub name: &'static str,
    /// Its shape.
    pub shape: Vec<Axis>,
    /// What it holds and in which units (the file's doc string for it).
    pub doc: String,
}

impl Port {
    /// A `[N, channels, height, width]` port.
    pub fn maps(
        name: &'static str,
        channels: usize,
        (height, width): (usize, usize),
        doc: &str,
    ) -> Self {
        Self {
            name,
            shape: vec![
                Axis::Batch,
                Axis::Fixed(channels),
                Axis::Fixed(height),
                Axis::Fixed(width),
            ],
            doc: doc.into(),
        }
    }
}

/// A graph under construction.
#[derive(Debug, Default)]
pub struct Graph {
    nodes: Vec<NodeProto>,
    initializers: Vec<TensorProto>,
    names: usize,
}

impl Graph {
    /// A fresh value name starting with `hint`.
    fn fresh(&mut self, hint: &str) -> String {
        self.names += 1;
        format!("{hint}_{}", self.names)
    }

    /// A `float32` initializer of shape `dims` holding `values` (row-major); returns its name.
    pub fn weight(&mut self, hint: &str, dims: &[usize], values: &[f32]) -> String {
        debug_assert_eq!(dims.iter().product::<usize>(), values.len());
        let raw = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.initializer(hint, dims, DATA_TYPE_FLOAT, raw)
    }

    /// A `float32` scalar (rank 0) initializer; returns its name.
    pub fn scalar(&mut self, hint: &str, value: f32) -> String {
        self.weight(hint, &[], &[value])
    }

    /// A one-dimensional `int64` initializer (shapes, pads, axes); returns its name.
    pub fn int64s(&mut self, hint: &str, values: &[i64]) -> String {
        let raw = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.initializer(hint, &[values.len()], DATA_TYPE_INT64, raw)
    }

    fn initializer(&mut self, hint: &str, dims: &[usize], data_type: i32, raw: Vec<u8>) -> String {
        let name = self.fresh(hint);
        self.initializers.push(TensorProto {
            dims: dims.iter().map(|&d| d as i64).collect(),
            data_type: Some(data_type),
            name: Some(name.clone()),
            raw_data: Some(raw),
        });
        name
    }

    /// Appends an `op` node reading `inputs` (an empty name skips an optional input) and
    /// returns the name of its one output.
    pub fn node(&mut self, op: &str, inputs: &[&str], attributes: Vec<AttributeProto>) -> String {
        let output = self.fresh(&op.to_ascii_lowercase());
        self.node_into(op, inputs, attributes, &output);
        output
    }

    /// [`Graph::node`] writing its output under the given name (a graph output).
    pub fn node_into(
        &mut self,
        op: &str,
        inputs: &[&str],
        attributes: Vec<AttributeProto>,
        output: &str,
    ) {
        let name = self.fresh(op);
        self.nodes.push(NodeProto {
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![output.to_string()],
            name: Some(name),
            op_type: Some(op.to_string()),
            attribute: attributes,
        });
    }

    /// The model: this graph with its declared inputs and outputs, the opset and the
    /// producer.
    pub fn finish(self, name: &str, doc: &str, inputs: &[Port], outputs: &[Port]) -> ModelProto {
        ModelProto {
            ir_version: Some(IR_VERSION),
            opset_import: vec![OperatorSetIdProto {
                domain: Some(String::new()),
                version: Some(OPSET),
            }],
            producer_name: Some("monoscale".into()),
            producer_version: Some(env!("CARGO_PKG_VERSION").into()),
            doc_string: Some(doc.into()),
            graph: Some(GraphProto {
                node: self.nodes,
                name: Some(name.into()),
                initializer: self.initializers,
                doc_string: Some(doc.into()),
                input: inputs.iter().map(value_info).collect(),
                output: outputs.iter().map(value_info).collect(),
            }),
        }
    }
}

/// The declaration of a `float32` port.
fn value_info(port: &Port) -> ValueInfoProto {
    let dim = port
        .shape
        .iter()
        .map(|axis| match axis {
            Axis::Batch => DimensionProto {
                dim_value: None,
                dim_param: Some(BATCH_AXIS.into()),
            },
            Axis::Fixed(size) => DimensionProto {
                dim_value: Some(*size as i64),
                dim_param: None,
            },
        })
        .collect();
    ValueInfoProto {
        name: Some(port.name.into()),
        r#type: Some(TypeProto {
            tensor_type: Some(TensorTypeProto {
                elem_type: Some(DATA_TYPE_FLOAT),
                shape: Some(TensorShapeProto { dim }),
            }),
        }),
        doc_string: Some(port.doc.clone()),
    }
}

/// An integer attribute.
pub fn int(name: &str, value: i64) -> AttributeProto {
    AttributeProto {
        name: Some(name.into()),
        r#type: Some(AttributeType::Int as i32),
        i: Some(value),
        ..Default::default()
    }
}

/// A float attribute.
pub fn float(name: &str, value: f32) -> AttributeProto {
    AttributeProto {
        name: Some(name.into()),
        r#type: Some(AttributeType::Float as i32),
        f: Some(value),
        ..Default::default()
    }
}

/// A string attribute.
pub fn string(name: &str, value: &str) -> AttributeProto {
    AttributeProto {
        name: Some(name.into()),
        r#type: Some(AttributeType::String as i32),
        s: Some(value.as_bytes().to_vec()),
        ..Default::default()
    }
}

/// An integer-list attribute.
pub fn ints(name: &str, values: &[usize]) -> AttributeProto {
    AttributeProto {
        name: Some(name.into()),
        r#type: Some(AttributeType::Ints as i32),
        ints: values.iter().map(|&v| v as i64).collect(),
        ..Default::default()
    }
}
