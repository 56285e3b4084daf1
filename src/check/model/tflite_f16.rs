//! Makes MediaPipe's float16 TFLite models loadable by tract.
//!
//! MediaPipe ships weights as float16 constants behind DEQUANTIZE ops, which tract does
//! not implement. This rewrites the flatbuffer in place: each such constant becomes a
//! float32 constant (its data appended at the end of the file, where a flatbuffer's
//! forward offsets can reach it), its consumers read it directly, and the DEQUANTIZE
//! ops are dropped from the operator list. Nothing else in the model changes.
//!
//! Field numbers are those of TensorFlow Lite's `schema.fbs`.

use anyhow::{bail, ensure, Context, Result};
use std::collections::{HashMap, HashSet};

const MODEL_OPERATOR_CODES: usize = 1;
const MODEL_SUBGRAPHS: usize = 2;
const MODEL_BUFFERS: usize = 4;
const OPCODE_DEPRECATED_BUILTIN: usize = 0;
const OPCODE_BUILTIN: usize = 3;
const SUBGRAPH_TENSORS: usize = 0;
const SUBGRAPH_OUTPUTS: usize = 2;
const SUBGRAPH_OPERATORS: usize = 3;
const TENSOR_TYPE: usize = 1;
const TENSOR_BUFFER: usize = 2;
const OPERATOR_OPCODE_INDEX: usize = 0;
const OPERATOR_INPUTS: usize = 1;
const OPERATOR_OUTPUTS: usize = 2;
const BUFFER_DATA: usize = 0;

const BUILTIN_DEQUANTIZE: i32 = 6;
const TENSOR_FLOAT32: u8 = 0;
const TENSOR_FLOAT16: u8 = 1;

/// A bounds-checked reader over the flatbuffer's bytes.
struct Flat<'a>(&'a mut Vec<u8>);

impl Flat<'_> {
    fn bytes<const N: usize>(&self, at: usize) -> Result<[u8; N]> {
        let end = at.checked_add(N).context("offset overflow")?;
        ensure!(end <= self.0.len(), "offset {at} past the end of the model ({} bytes)", self.0.len());
        Ok(self.0[at..end].try_into().expect("length checked"))
    }
    fn u16(&self, at: usize) -> Result<u16> {
        Ok(u16::from_le_bytes(self.bytes(at)?))
    }
    fn u32(&self, at: usize) -> Result<u32> {
        Ok(u32::from_le_bytes(self.bytes(at)?))
    }
    fn set_u32(&mut self, at: usize, v: u32) -> Result<()> {
        self.bytes::<4>(at)?;
        self.0[at..at + 4].copy_from_slice(&v.to_le_bytes());
        Ok(())
    }
    /// Position of field `id` of the table at `table`, `None` when absent (default).
    fn field(&self, table: usize, id: usize) -> Result<Option<usize>> {
        let soffset = i32::from_le_bytes(self.bytes(table)?) as i64;
        let vtable = usize::try_from(table as i64 - soffset).context("bad vtable offset")?;
        let slot = 4 + 2 * id;
        if slot + 2 > self.u16(vtable)? as usize {
            return Ok(None);
        }
        let off = self.u16(vtable + slot)? as usize;
        Ok((off != 0).then_some(table + off))
    }
    fn deref(&self, at: usize) -> Result<usize> {
        Ok(at + self.u32(at)? as usize)
    }
    /// (first element, length) of the vector in field `id`.
    fn vector(&self, table: usize, id: usize) -> Result<Option<(usize, usize)>> {
        let Some(f) = self.field(table, id)? else { return Ok(None) };
        let v = self.deref(f)?;
        Ok(Some((v + 4, self.u32(v)? as usize)))
    }
    fn table_in_vector(&self, start: usize, i: usize) -> Result<usize> {
        self.deref(start + 4 * i)
    }
    fn scalar_u32(&self, table: usize, id: usize) -> Result<u32> {
        Ok(match self.field(table, id)? {
            Some(p) => self.u32(p)?,
            None => 0,
        })
    }
}

/// The rewritten model and how many DEQUANTIZE ops were folded.
pub(crate) fn fold_float16_dequantize(mut model: Vec<u8>) -> Result<(Vec<u8>, usize)> {
    ensure!(model.len() >= 8, "too short to be a TFLite model ({} bytes)", model.len());
    if &model[4..8] != b"TFL3" {
        bail!("not a TFLite flatbuffer (file identifier {:?}, expected \"TFL3\")", String::from_utf8_lossy(&model[4..8]));
    }
    let mut f = Flat(&mut model);
    let root = f.u32(0)? as usize;
    let (codes, ncodes) = f.vector(root, MODEL_OPERATOR_CODES)?.context("model has no operator codes")?;
    let mut is_dequantize = Vec::with_capacity(ncodes);
    for i in 0..ncodes {
        let t = f.table_in_vector(codes, i)?;
        let deprecated = match f.field(t, OPCODE_DEPRECATED_BUILTIN)? {
            Some(p) => f.bytes::<1>(p)?[0] as i32,
            None => 0,
        };
        let builtin = f.scalar_u32(t, OPCODE_BUILTIN)? as i32;
        is_dequantize.push(deprecated == BUILTIN_DEQUANTIZE || builtin == BUILTIN_DEQUANTIZE);
    }
    let buffers = f.vector(root, MODEL_BUFFERS)?.context("model has no buffers")?;
    let (subgraphs, nsub) = f.vector(root, MODEL_SUBGRAPHS)?.context("model has no subgraphs")?;
    let mut folded = 0;
    for s in 0..nsub {
        let sg = f.table_in_vector(subgraphs, s)?;
        folded += fold_subgraph(&mut f, sg, &is_dequantize, buffers)?;
    }
    Ok((model, folded))
}

/// Folds one subgraph's DEQUANTIZE ops: their float16 inputs become float32 constants, their
/// readers read those directly, the ops are dropped. `buffers`: (first, count) of the model's.
fn fold_subgraph(f: &mut Flat, sg: usize, is_dequantize: &[bool], buffers: (usize, usize)) -> Result<usize> {
    let (tensors, ntensors) = f.vector(sg, SUBGRAPH_TENSORS)?.context("subgraph has no tensors")?;
    let Some((ops, nops)) = f.vector(sg, SUBGRAPH_OPERATORS)? else { return Ok(0) };
    let mut redirect: HashMap<u32, u32> = HashMap::new();
    let mut converted: HashSet<usize> = HashSet::new();
    let mut keep = Vec::with_capacity(nops);
    for i in 0..nops {
        let op = f.table_in_vector(ops, i)?;
        let code = f.scalar_u32(op, OPERATOR_OPCODE_INDEX)? as usize;
        ensure!(code < is_dequantize.len(), "operator {i} names operator code {code} of {}", is_dequantize.len());
        if !is_dequantize[code] {
            keep.push(i);
            continue;
        }
        let (ins, nin) = f.vector(op, OPERATOR_INPUTS)?.context("DEQUANTIZE without inputs")?;
        let (outs, nout) = f.vector(op, OPERATOR_OUTPUTS)?.context("DEQUANTIZE without outputs")?;
        ensure!(nin == 1 && nout == 1, "DEQUANTIZE op {i} has {nin} inputs and {nout} outputs");
        let (tin, tout) = (f.u32(ins)?, f.u32(outs)?);
        ensure!((tin as usize) < ntensors && (tout as usize) < ntensors, "DEQUANTIZE op {i} names a missing tensor");
        let t = f.table_in_vector(tensors, tin as usize)?;
        let type_pos = f.field(t, TENSOR_TYPE)?.context("DEQUANTIZE input has no type")?;
        let buffer = f.scalar_u32(t, TENSOR_BUFFER)? as usize;
        ensure!(buffer != 0 && buffer < buffers.1, "DEQUANTIZE op {i} reads tensor {tin}, which is not a constant");
        match f.bytes::<1>(type_pos)?[0] {
            TENSOR_FLOAT16 => {}
            TENSOR_FLOAT32 if converted.contains(&buffer) => {}
            other => bail!("DEQUANTIZE op {i} reads a tensor of type {other}; only float16 constants are supported"),
        }
        if converted.insert(buffer) {
            widen_buffer(f, buffers.0, buffer)?;
        }
        f.0[type_pos] = TENSOR_FLOAT32;
        redirect.insert(tout, tin);
    }
    if redirect.is_empty() {
        return Ok(0);
    }
    let rewire = |f: &mut Flat, start: usize, n: usize| -> Result<()> {
        for k in 0..n {
            let p = start + 4 * k;
            if let Some(&to) = redirect.get(&f.u32(p)?) {
                f.set_u32(p, to)?;
            }
        }
        Ok(())
    };
    for i in 0..nops {
        let op = f.table_in_vector(ops, i)?;
        if let Some((ins, n)) = f.vector(op, OPERATOR_INPUTS)? {
            rewire(f, ins, n)?;
        }
    }
    if let Some((outs, n)) = f.vector(sg, SUBGRAPH_OUTPUTS)? {
        rewire(f, outs, n)?;
    }
    // Compact the operator vector: element offsets are relative to their own slot.
    for (new, &old) in keep.iter().enumerate() {
        let target = f.table_in_vector(ops, old)?;
        let slot = ops + 4 * new;
        f.set_u32(slot, (target - slot) as u32)?;
    }
    f.set_u32(ops - 4, keep.len() as u32)?;
    Ok(nops - keep.len())
}

/// Rewrites constant buffer `buffer` from float16 to float32: the new data is appended to
/// the model (16-byte aligned) and the buffer's data field pointed at it.
fn widen_buffer(f: &mut Flat, buffers: usize, buffer: usize) -> Result<()> {
    let b = f.table_in_vector(buffers, buffer)?;
    let data_field = f.field(b, BUFFER_DATA)?.context("constant buffer has no data")?;
    let data = f.deref(data_field)?;
    let len = f.u32(data)? as usize;
    ensure!(data + 4 + len <= f.0.len(), "buffer {buffer} runs past the end of the model");
    let as_f32: Vec<u8> =
        f.0[data + 4..data + 4 + len].chunks_exact(2).flat_map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32().to_le_bytes()).collect();
    // The vector's data 16-byte aligned, its length just before.
    while !(f.0.len() + 4).is_multiple_of(16) {
        f.0.push(0);
    }
    let vector = f.0.len();
    f.0.extend_from_slice(&(as_f32.len() as u32).to_le_bytes());
    f.0.extend_from_slice(&as_f32);
    let rel = u32::try_from(vector - data_field).context("model too large to rewrite")?;
    f.set_u32(data_field, rel)
}
