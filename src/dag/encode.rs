//! Compressed, randomly accessible encodings of the DAG geometry (seed §2.4.4, Table 2.3),
//! and the size reports of the plain structures the seed compares against (Tables 2.1, 2.4).
//!
//! Each compression is switchable ([`EncodeOptions`]); the encoded form is two flat u32
//! arrays that a compute shader can traverse directly: a small `header` and the `words`
//! holding every level's node bytes and pointer table. All multi-byte fields are
//! little-endian and byte-aligned (not word-aligned), so byte `a` of a level starting at
//! word `base` is `(words[base + a / 4] >> 8 * (a % 4)) & 0xff`.
//!
//! # Header (u32 words)
//!
//! `[0]` [`HEADER_MAGIC`], `[1]` L (node levels), `[2]` [`EncodeOptions::bits`],
//! `[3]` `words.len()`; then one record of [`LEVEL_WORDS`] words per level d = 0..L at
//! `HEADER_WORDS + LEVEL_WORDS · d`, fields indexed by the `F_*` constants:
//! data base (word index), data bytes, mask bytes (1 or 4), offset bytes (0..=8, width of
//! each stored offset), pointer mode (0 = none: the children are the leaf voxels; 1..=4 =
//! fixed-width byte address; [`POINTERS_ENTROPY`] — with byte pointers and entropy both
//! on, each level has the smaller of the two), table base (word index), table entries,
//! node count.
//!
//! # Node (at byte address `a` of its level; the root is address 0 of level 0)
//!
//! ```text
//! mask       mask_bytes: childmask in the low byte; a 32-bit mask word has 24 zero bits
//! offsets    (n − i) × offset_bytes, for child ranks i..n (n = popcount(mask),
//!            i = 1 with the implicit first offset, whose value is always 1, else 0)
//! pointers   n child pointers: byte addresses within level d + 1, fixed width, or
//!            entropy-coded (variable length, hence stored after the fixed-width offsets)
//! ```
//!
//! Nodes of the lowest level L − 1 are the mask alone: their children are the leaf voxels,
//! with offsets rank + 1 and reference [`LEAF`].
//!
//! Pointers store byte addresses, not node indices: an index would need an index → address
//! table (memory and one more dependent load per step), while an address is usable as is;
//! the price is up to 2 more bits per pointer where nodes are word-sized.
//!
//! Entropy-coded pointer (seed §2.4.4): the low 2 bits of its first byte are the type t;
//! it is t + 1 bytes long and its value is `(little-endian integer of those bytes) >> 2`:
//! t = 0, 1, 2 → a 6-, 14- or 22-bit index into the level's table (u32 byte addresses at
//! `words[table base..]`, sorted by use, most used first); t = 3 → a 30-bit absolute byte
//! address. The k-th child needs the lengths of the preceding ≤ 7 pointers of its node.
//!
//! # Traversal sketch (what [`EncodedDag::child`] does)
//!
//! ```text
//! rec = HEADER_WORDS + LEVEL_WORDS * d; base = header[rec + F_DATA_BASE]
//! mask = byte(node); if bit k of mask is clear: no child
//! r = popcount(mask & ((1 << k) - 1)); n = popcount(mask); i = header[2] & 1
//! if pointer mode == 0: child = LEAF, offset = r + 1
//! offset = r < i ? 1 : le(node + mask_bytes + (r - i) * offset_bytes, offset_bytes)
//! p = node + mask_bytes + (n - i) * offset_bytes
//! fixed w:  child = le(p + r * w, w)
//! entropy:  repeat r times { p += (byte(p) & 3) + 1 }; t = byte(p) & 3
//!           v = le(p, t + 1) >> 2; child = t == 3 ? v : words[table_base + v]
//! ```

use rustc_hash::{FxHashMap, FxHashSet};

use super::Dag;

/// A node reference: a node id for [`Dag`], a byte address within the level for
/// [`EncodedDag`]; [`LEAF`] for the implicit leaf voxels.
pub type NodeRef = u32;
/// Reference of the implicit leaf voxels (as [`Dag::child`] returns).
pub const LEAF: NodeRef = u32::MAX;

/// The traversal interface shared by the in-memory DAG and its encodings.
pub trait DagGeometry {
    /// L: node levels (level L holds the leaf voxels).
    fn levels(&self) -> u32;
    fn root(&self) -> NodeRef;
    /// Child `k` (0..8, bit 0 = x) of `node` at `level`: (child reference, offset).
    fn child(&self, level: u32, node: NodeRef, k: u32) -> Option<(NodeRef, u64)>;
}

impl DagGeometry for Dag {
    fn levels(&self) -> u32 {
        self.levels
    }
    fn root(&self) -> NodeRef {
        0
    }
    fn child(&self, level: u32, node: NodeRef, k: u32) -> Option<(NodeRef, u64)> {
        Dag::child(self, level, node, k)
    }
}

/// The geometry compressions of seed §2.4.4; each one can be switched on its own.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct EncodeOptions {
    /// Do not store the first child's offset (always 1).
    pub implicit_first_offset: bool,
    /// Per level, the fewest whole bytes holding every stored offset (else 4, or 8 where
    /// some offset of the level needs more than 32 bits).
    pub byte_offsets: bool,
    /// Per level, the fewest whole bytes holding every child pointer (else 4).
    pub byte_pointers: bool,
    /// 8-bit childmask (else a 32-bit word with 24 bits of padding, as the original DAG).
    pub mask8: bool,
    /// Entropy-coded pointers with a per-level table of the most used ones. Together with
    /// `byte_pointers`, each level takes whichever of the two is smaller.
    pub entropy_pointers: bool,
}

impl EncodeOptions {
    /// The offset-augmented DAG: everything explicit, 32-bit words.
    pub fn plain() -> Self {
        Self::default()
    }

    /// Every compression on.
    pub fn all() -> Self {
        Self::from_bits(31)
    }

    /// Bit 0 implicit first offset, 1 byte offsets, 2 byte pointers, 3 mask8, 4 entropy
    /// (the header's flags word).
    pub fn bits(self) -> u32 {
        self.implicit_first_offset as u32
            | (self.byte_offsets as u32) << 1
            | (self.byte_pointers as u32) << 2
            | (self.mask8 as u32) << 3
            | (self.entropy_pointers as u32) << 4
    }

    pub fn from_bits(b: u32) -> Self {
        Self {
            implicit_first_offset: b & 1 != 0,
            byte_offsets: b & 2 != 0,
            byte_pointers: b & 4 != 0,
            mask8: b & 8 != 0,
            entropy_pointers: b & 16 != 0,
        }
    }

    /// The rows of seed Table 2.3: plain, each compression alone, all.
    pub fn table_2_3_rows() -> Vec<(&'static str, Self)> {
        vec![
            ("Uncompressed", Self::plain()),
            ("Implicit offset", Self::from_bits(1)),
            ("Offset compression", Self::from_bits(2)),
            ("Pointer compression", Self::from_bits(4)),
            ("8-bit childmask", Self::from_bits(8)),
            ("Pointer entropy", Self::from_bits(16)),
            ("Combined", Self::all()),
        ]
    }
}

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum EncodeError {
    #[error("level {level}: {bytes} bytes do not fit {bits}-bit pointers")]
    LevelTooLarge { level: u32, bytes: u64, bits: u32 },
    #[error("the full SVO has {svo_nodes} nodes, over the limit of {limit}")]
    TooLarge { svo_nodes: u64, limit: u64 },
    #[error("{0}")]
    Invalid(String),
}

pub const HEADER_MAGIC: u32 = u32::from_le_bytes(*b"VWGE");
/// Global header words before the level records.
pub const HEADER_WORDS: usize = 4;
/// Words per level record.
pub const LEVEL_WORDS: usize = 8;
pub const F_DATA_BASE: usize = 0;
pub const F_DATA_BYTES: usize = 1;
pub const F_MASK_BYTES: usize = 2;
pub const F_OFFSET_BYTES: usize = 3;
pub const F_POINTER_MODE: usize = 4;
pub const F_TABLE_BASE: usize = 5;
pub const F_TABLE_LEN: usize = 6;
pub const F_NODE_COUNT: usize = 7;
/// Pointer mode: the children are the leaf voxels (no pointers, no offsets stored).
pub const POINTERS_NONE: u32 = 0;
/// Pointer mode: entropy-coded pointers.
pub const POINTERS_ENTROPY: u32 = 5;
/// Largest table index per entropy type 0, 1, 2 (exclusive).
pub const ENTROPY_INDEX_LIMITS: [u32; 3] = [1 << 6, 1 << 14, 1 << 22];

/// Where a level's bytes went.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LevelSize {
    pub nodes: u64,
    pub mask_bytes: u64,
    pub offset_bytes: u64,
    pub pointer_bytes: u64,
    pub table_bytes: u64,
    /// To the next word boundary after the node data.
    pub padding_bytes: u64,
}

impl LevelSize {
    pub fn total(&self) -> u64 {
        self.mask_bytes + self.offset_bytes + self.pointer_bytes + self.table_bytes + self.padding_bytes
    }
}

/// A level's parameters, as read back from the header.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct LevelParams {
    data_base: usize,
    data_bytes: u32,
    mask_bytes: u32,
    offset_bytes: u32,
    pointer_mode: u32,
    table_base: usize,
    table_len: u32,
    node_count: u32,
}

/// An encoded DAG geometry: `header` + `words` are all a GPU traversal needs.
#[derive(Clone, Debug, PartialEq)]
pub struct EncodedDag {
    pub options: EncodeOptions,
    pub header: Vec<u32>,
    pub words: Vec<u32>,
    /// Per level, where the bytes went (not needed for traversal).
    pub level_sizes: Vec<LevelSize>,
    params: Vec<LevelParams>,
}

/// Fewest whole bytes holding `v` (0 for 0).
pub fn bytes_for(v: u64) -> u32 {
    (64 - v.leading_zeros()).div_ceil(8)
}

/// Whether a level record's widths (mask bytes, offset bytes, pointer mode) are ones
/// [`encode`] writes under `opts`. The ray caster takes the mask and offset widths and the
/// pointer kind from the option bits, not from the record, so a file whose records disagree
/// with its options would be walked with other strides on the GPU than on the CPU.
pub fn record_fits_options(opts: EncodeOptions, lowest: bool, mask_bytes: u32, offset_bytes: u32, mode: u32) -> bool {
    let mask = mask_bytes == if opts.mask8 { 1 } else { 4 };
    if lowest {
        return mask && offset_bytes == 0 && mode == POINTERS_NONE;
    }
    let offsets = if opts.byte_offsets {
        offset_bytes <= 8
    } else {
        offset_bytes == 4 || offset_bytes == 8
    };
    let fixed = if opts.byte_pointers {
        (1..=4).contains(&mode)
    } else {
        mode == 4
    };
    let pointers = if opts.entropy_pointers {
        // Entropy where it is smaller; byte pointers where they are (or the table cannot
        // reach the level below); without byte pointers, the table or an error.
        mode == POINTERS_ENTROPY || opts.byte_pointers && fixed
    } else {
        fixed
    };
    mask && offsets && pointers
}

/// Length in bytes of the entropy-coded form of table index `i` (None: not encodable).
fn entropy_index_len(i: usize) -> Option<u32> {
    ENTROPY_INDEX_LIMITS
        .iter()
        .position(|&lim| i < lim as usize)
        .map(|t| t as u32 + 1)
}

/// How the pointers of one level are stored.
enum Pointers {
    None,
    Fixed(u32),
    /// Table index per child node id (usize::MAX: absolute), and the table (byte addresses).
    Entropy(Vec<usize>, Vec<u32>),
}

/// Picks the entropy table of one level: child ids sorted by use (ties by id, so the table
/// does not depend on the other options), kept while an entry saves more than its 4 bytes.
fn entropy_table(children: &[u32], child_count: usize) -> (Vec<usize>, Vec<u32>, u64) {
    let mut uses = vec![0u64; child_count];
    for &c in children {
        uses[c as usize] += 1;
    }
    let mut order: Vec<u32> = (0..child_count as u32).filter(|&c| uses[c as usize] > 0).collect();
    order.sort_by_key(|&c| (std::cmp::Reverse(uses[c as usize]), c));
    // Gains c·(4 − len(i)) − 4 are non-increasing along `order`, so the best table is the
    // longest prefix of positive gains.
    let mut index = vec![usize::MAX; child_count];
    let mut table = Vec::new();
    let mut bytes = 0u64;
    for (i, &c) in order.iter().enumerate() {
        let u = uses[c as usize];
        match entropy_index_len(i) {
            Some(len) if u * (4 - len as u64) > 4 => {
                index[c as usize] = i;
                table.push(c);
                bytes += u * len as u64 + 4;
            }
            _ => {
                bytes += order[i..].iter().map(|&c| 4 * uses[c as usize]).sum::<u64>();
                break;
            }
        }
    }
    (index, table, bytes)
}

/// Encodes the geometry of `dag`.
pub fn encode(dag: &Dag, opts: EncodeOptions) -> Result<EncodedDag, EncodeError> {
    encode_mapped(dag, opts).map(|(e, _)| e)
}

/// Encodes the geometry of `dag`; also returns, per level, the byte address of every node id.
pub fn encode_mapped(dag: &Dag, opts: EncodeOptions) -> Result<(EncodedDag, Vec<Vec<u32>>), EncodeError> {
    let levels = dag.levels as usize;
    if dag.nodes.len() != levels {
        return Err(EncodeError::Invalid(format!(
            "{} node levels for L = {levels}",
            dag.nodes.len()
        )));
    }
    let skip = opts.implicit_first_offset as usize;
    let mask_bytes = if opts.mask8 { 1 } else { 4 };
    let mut data: Vec<Vec<u8>> = vec![Vec::new(); levels];
    let mut tables: Vec<Vec<u32>> = vec![Vec::new(); levels];
    let mut addr: Vec<Vec<u32>> = vec![Vec::new(); levels];
    let mut sizes = vec![LevelSize::default(); levels];
    let mut modes = vec![(0u32, POINTERS_NONE); levels]; // (offset bytes, pointer mode)
    // Bottom-up: a level's pointer widths depend on the byte addresses of the level below.
    for d in (0..levels).rev() {
        let lvl = &dag.nodes[d];
        let n = lvl.len();
        let leaf_parent = d + 1 == levels;
        let (offset_bytes, pointers) = if leaf_parent {
            (0, Pointers::None)
        } else {
            let stored = |i: usize| {
                let f = lvl.first[i] as usize;
                f + skip..f + lvl.masks[i].count_ones() as usize
            };
            let max_off = (0..n)
                .flat_map(|i| lvl.offsets[stored(i)].iter().copied())
                .max()
                .unwrap_or(0);
            let ob = if opts.byte_offsets {
                bytes_for(max_off)
            } else if max_off <= u32::MAX as u64 {
                4
            } else {
                8
            };
            let below = &addr[d + 1];
            let max_addr = below.last().copied().unwrap_or(0) as u64;
            let fixed = if opts.byte_pointers {
                bytes_for(max_addr).max(1)
            } else {
                4
            };
            let pointers = if !opts.entropy_pointers {
                Pointers::Fixed(fixed)
            } else if max_addr >= 1 << 30 {
                // No 30-bit absolute pointer reaches the level below.
                if !opts.byte_pointers {
                    return Err(EncodeError::LevelTooLarge {
                        level: d as u32 + 1,
                        bytes: data[d + 1].len() as u64,
                        bits: 30,
                    });
                }
                Pointers::Fixed(fixed)
            } else {
                let (index, table, bytes) = entropy_table(&lvl.children, below.len());
                if opts.byte_pointers && bytes >= fixed as u64 * lvl.children.len() as u64 {
                    Pointers::Fixed(fixed)
                } else {
                    let table = table.iter().map(|&c| below[c as usize]).collect();
                    Pointers::Entropy(index, table)
                }
            };
            (ob, pointers)
        };
        let mut buf: Vec<u8> = Vec::new();
        let mut at = Vec::with_capacity(n);
        let s = &mut sizes[d];
        for i in 0..n {
            at.push(u32::try_from(buf.len()).map_err(|_| EncodeError::LevelTooLarge {
                level: d as u32,
                bytes: buf.len() as u64,
                bits: 32,
            })?);
            let mask = lvl.masks[i];
            buf.extend_from_slice(&(mask as u32).to_le_bytes()[..mask_bytes]);
            s.mask_bytes += mask_bytes as u64;
            if leaf_parent {
                continue;
            }
            let kids = lvl.first[i] as usize..lvl.first[i] as usize + mask.count_ones() as usize;
            for &o in &lvl.offsets[kids.start + skip..kids.end] {
                buf.extend_from_slice(&o.to_le_bytes()[..offset_bytes as usize]);
                s.offset_bytes += offset_bytes as u64;
            }
            for &c in &lvl.children[kids] {
                let before = buf.len();
                match &pointers {
                    Pointers::None => unreachable!("inner levels have pointers"),
                    Pointers::Fixed(w) => {
                        buf.extend_from_slice(&addr[d + 1][c as usize].to_le_bytes()[..*w as usize]);
                    }
                    Pointers::Entropy(index, _) => {
                        let i = index[c as usize];
                        let (t, v) = if i == usize::MAX {
                            (3, addr[d + 1][c as usize])
                        } else {
                            (entropy_index_len(i).expect("table indices fit") - 1, i as u32)
                        };
                        buf.extend_from_slice(&(v << 2 | t).to_le_bytes()[..t as usize + 1]);
                    }
                }
                s.pointer_bytes += (buf.len() - before) as u64;
            }
        }
        if u32::try_from(buf.len()).is_err() {
            return Err(EncodeError::LevelTooLarge {
                level: d as u32,
                bytes: buf.len() as u64,
                bits: 32,
            });
        }
        s.nodes = n as u64;
        s.padding_bytes = (buf.len().next_multiple_of(4) - buf.len()) as u64;
        modes[d] = match pointers {
            Pointers::None => (offset_bytes, POINTERS_NONE),
            Pointers::Fixed(w) => (offset_bytes, w),
            Pointers::Entropy(_, table) => {
                s.table_bytes = 4 * table.len() as u64;
                tables[d] = table;
                (offset_bytes, POINTERS_ENTROPY)
            }
        };
        data[d] = buf;
        addr[d] = at;
    }
    let mut header = vec![HEADER_MAGIC, dag.levels, opts.bits(), 0];
    let mut words: Vec<u32> = Vec::new();
    for d in 0..levels {
        let data_base = words.len() as u32;
        words.extend(
            data[d]
                .chunks(4)
                .map(|c| c.iter().rev().fold(0u32, |w, &b| w << 8 | b as u32)),
        );
        let table_base = words.len() as u32;
        words.extend_from_slice(&tables[d]);
        let mut rec = [0u32; LEVEL_WORDS];
        rec[F_DATA_BASE] = data_base;
        rec[F_DATA_BYTES] = data[d].len() as u32;
        rec[F_MASK_BYTES] = mask_bytes as u32;
        rec[F_OFFSET_BYTES] = modes[d].0;
        rec[F_POINTER_MODE] = modes[d].1;
        rec[F_TABLE_BASE] = table_base;
        rec[F_TABLE_LEN] = tables[d].len() as u32;
        rec[F_NODE_COUNT] = dag.nodes[d].len() as u32;
        header.extend_from_slice(&rec);
    }
    header[3] = u32::try_from(words.len()).map_err(|_| EncodeError::Invalid("over 2^32 words".into()))?;
    let mut e = EncodedDag::from_parts(header, words)?;
    e.level_sizes = sizes;
    Ok((e, addr))
}

impl EncodedDag {
    /// Reads back an encoding from its two arrays (as a shader would see them), checking
    /// the header. `level_sizes` is left empty.
    pub fn from_parts(header: Vec<u32>, words: Vec<u32>) -> Result<Self, EncodeError> {
        let bad = |m: String| Err(EncodeError::Invalid(m));
        if header.len() < HEADER_WORDS || header[0] != HEADER_MAGIC {
            return bad("not an encoded DAG header".into());
        }
        let levels = header[1] as usize;
        if header.len() != HEADER_WORDS + LEVEL_WORDS * levels {
            return bad(format!("header of {} words for {levels} levels", header.len()));
        }
        if header[2] >= 32 || header[3] as usize != words.len() {
            return bad("bad flags or word count".into());
        }
        let mut params = Vec::with_capacity(levels);
        for d in 0..levels {
            let r = &header[HEADER_WORDS + LEVEL_WORDS * d..][..LEVEL_WORDS];
            let p = LevelParams {
                data_base: r[F_DATA_BASE] as usize,
                data_bytes: r[F_DATA_BYTES],
                mask_bytes: r[F_MASK_BYTES],
                offset_bytes: r[F_OFFSET_BYTES],
                pointer_mode: r[F_POINTER_MODE],
                table_base: r[F_TABLE_BASE] as usize,
                table_len: r[F_TABLE_LEN],
                node_count: r[F_NODE_COUNT],
            };
            let data_end = p.data_base + (p.data_bytes as usize).div_ceil(4);
            let ok = (p.mask_bytes == 1 || p.mask_bytes == 4)
                && p.offset_bytes <= 8
                && p.pointer_mode <= POINTERS_ENTROPY
                && (p.pointer_mode == POINTERS_NONE) == (d + 1 == levels)
                && data_end <= words.len()
                && p.table_base + p.table_len as usize <= words.len()
                && (p.pointer_mode == POINTERS_ENTROPY || p.table_len == 0);
            if !ok {
                return bad(format!("level {d}: bad record {r:?}"));
            }
            params.push(p);
        }
        Ok(Self {
            options: EncodeOptions::from_bits(header[2]),
            header,
            words,
            level_sizes: Vec::new(),
            params,
        })
    }

    pub fn levels(&self) -> u32 {
        self.params.len() as u32
    }

    /// Bytes of both arrays.
    pub fn size_bytes(&self) -> u64 {
        4 * (self.header.len() + self.words.len()) as u64
    }

    /// Nodes of `level`.
    pub fn node_count(&self, level: u32) -> u32 {
        self.params[level as usize].node_count
    }

    fn byte(&self, base: usize, a: usize) -> u32 {
        self.words[base + a / 4] >> (8 * (a % 4)) & 0xff
    }

    /// The little-endian integer of `n` ≤ 8 bytes at byte `a` of the level at word `base`.
    fn read(&self, base: usize, a: usize, n: u32) -> u64 {
        (0..n as usize).fold(0, |v, i| v | (self.byte(base, a + i) as u64) << (8 * i))
    }

    /// Byte address (within the level) of the pointers of the node at `node`, and its mask.
    fn pointers_at(&self, p: &LevelParams, node: usize) -> (usize, u32) {
        let mask = self.byte(p.data_base, node);
        let stored = mask
            .count_ones()
            .saturating_sub(self.options.implicit_first_offset as u32);
        (node + (p.mask_bytes + stored * p.offset_bytes) as usize, mask)
    }

    fn entropy_len(&self, p: &LevelParams, a: usize) -> usize {
        (self.byte(p.data_base, a) & 3) as usize + 1
    }

    /// The child `k` of the node at byte address `node` of `level`: (child address or
    /// [`LEAF`], offset) — the offsets [`Dag::child`] gives.
    pub fn child(&self, level: u32, node: NodeRef, k: u32) -> Option<(NodeRef, u64)> {
        let p = &self.params[level as usize];
        let node = node as usize;
        let (mut ptr, mask) = self.pointers_at(p, node);
        if mask >> k & 1 == 0 {
            return None;
        }
        let rank = (mask & ((1 << k) - 1)).count_ones();
        if p.pointer_mode == POINTERS_NONE {
            return Some((LEAF, rank as u64 + 1));
        }
        let skip = self.options.implicit_first_offset as u32;
        let offset = if rank < skip {
            1
        } else {
            let at = node + (p.mask_bytes + (rank - skip) * p.offset_bytes) as usize;
            self.read(p.data_base, at, p.offset_bytes)
        };
        let child = if p.pointer_mode == POINTERS_ENTROPY {
            for _ in 0..rank {
                ptr += self.entropy_len(p, ptr);
            }
            let len = self.entropy_len(p, ptr);
            let v = (self.read(p.data_base, ptr, len as u32) >> 2) as u32;
            if len == 4 {
                v
            } else {
                self.words[p.table_base + v as usize]
            }
        } else {
            self.read(p.data_base, ptr + (rank * p.pointer_mode) as usize, p.pointer_mode) as u32
        };
        Some((child, offset))
    }

    /// Bytes of the node at `node` of `level` (the next node starts right after it).
    pub fn node_size(&self, level: u32, node: NodeRef) -> u32 {
        let p = &self.params[level as usize];
        let (ptr, mask) = self.pointers_at(p, node as usize);
        let n = mask.count_ones() as usize;
        let end = match p.pointer_mode {
            POINTERS_NONE => ptr,
            POINTERS_ENTROPY => (0..n).fold(ptr, |a, _| a + self.entropy_len(p, a)),
            w => ptr + n * w as usize,
        };
        (end - node as usize) as u32
    }

    /// Byte addresses of every node of `level`, by walking the level's bytes.
    pub fn node_addresses(&self, level: u32) -> Vec<NodeRef> {
        let p = &self.params[level as usize];
        let mut out = Vec::with_capacity(p.node_count as usize);
        let mut a = 0u32;
        while a < p.data_bytes {
            out.push(a);
            a += self.node_size(level, a);
        }
        out
    }
}

impl DagGeometry for EncodedDag {
    fn levels(&self) -> u32 {
        EncodedDag::levels(self)
    }
    fn root(&self) -> NodeRef {
        0
    }
    fn child(&self, level: u32, node: NodeRef, k: u32) -> Option<(NodeRef, u64)> {
        EncodedDag::child(self, level, node, k)
    }
}

/// Seed Table 2.3 for `dag`: (row name, bytes of the encoding).
pub fn table_2_3(dag: &Dag) -> Result<Vec<(String, u64)>, EncodeError> {
    EncodeOptions::table_2_3_rows()
        .into_iter()
        .map(|(name, o)| Ok((name.to_string(), encode(dag, o)?.size_bytes())))
        .collect()
}

/// Bits → whole bytes.
fn bits_to_bytes(bits: u128) -> u64 {
    bits.div_ceil(8) as u64
}

/// The original geometry-only DAG [KSA13] as the seed counts it: a 32-bit mask word and a
/// 32-bit pointer per child, no offsets.
pub fn original_dag_bytes(dag: &Dag) -> u64 {
    let levels = dag.nodes.len();
    dag.nodes
        .iter()
        .enumerate()
        .map(|(d, l)| 4 * l.len() as u64 + if d + 1 < levels { 4 * l.children.len() as u64 } else { 0 })
        .sum()
}

/// A standard SVO (seed §2.5.4): 8-bit mask + 32-bit pointer per inner node, and an
/// `attr_bits` attribute per node (leaves have no mask or pointer).
pub fn svo_bytes(dag: &Dag, attr_bits: u32) -> u64 {
    let inner = (dag.svo_node_count() - dag.voxel_count()) as u128;
    bits_to_bytes(inner * 40 + dag.svo_node_count() as u128 * attr_bits as u128)
}

/// A pointerless SVO [SK06]: as [`svo_bytes`] without the pointers.
pub fn psvo_bytes(dag: &Dag, attr_bits: u32) -> u64 {
    let inner = (dag.svo_node_count() - dag.voxel_count()) as u128;
    bits_to_bytes(inner * 8 + dag.svo_node_count() as u128 * attr_bits as u128)
}

/// Options of the colored-DAG count.
#[derive(Clone, Copy, Debug)]
pub struct CdagOptions {
    /// Bits of the color stored in every node.
    pub attr_bits: u32,
    /// Refuse DAGs whose full SVO (walked node by node) has more nodes than this.
    pub max_svo_nodes: u64,
}

impl Default for CdagOptions {
    fn default() -> Self {
        Self {
            attr_bits: 24,
            max_svo_nodes: 1 << 28,
        }
    }
}

/// The naive colored DAG [KSA13 + colors]: subtrees merged only when geometry and colors
/// match.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CdagStats {
    /// Distinct nodes per level 0..=L (level L: the leaves, one per distinct leaf color).
    pub nodes: Vec<u64>,
    /// Child pointers over all nodes.
    pub pointers: u64,
    /// 32-bit mask word + 32-bit pointers per inner node, `attr_bits` per node.
    pub bytes: u64,
}

impl CdagStats {
    pub fn node_count(&self) -> u64 {
        self.nodes.iter().sum()
    }
}

/// Counts the colored DAG of `dag` (colors: `dag.attributes.colors`) in one depth-first
/// walk of the full SVO, interning each node bottom-up (post-order) as (mask, child ids,
/// color): time linear in Λ; memory the stack (L frames) and one table entry per
/// distinct node.
pub fn cdag_stats(dag: &Dag, opts: &CdagOptions) -> Result<CdagStats, EncodeError> {
    let lambda = dag.svo_node_count();
    if lambda > opts.max_svo_nodes {
        return Err(EncodeError::TooLarge {
            svo_nodes: lambda,
            limit: opts.max_svo_nodes,
        });
    }
    let colors = &dag.attributes.colors;
    if colors.len() as u64 != lambda {
        return Err(EncodeError::Invalid(format!(
            "{} colors for Λ = {lambda}",
            colors.len()
        )));
    }
    let levels = dag.levels as usize;
    let mut stats = CdagStats {
        nodes: vec![0; levels + 1],
        ..Default::default()
    };
    if lambda == 0 || levels == 0 {
        return Ok(stats);
    }
    struct Frame {
        node: u32,
        index: u64,
        k: u32,
        kids: [u32; 8],
        n: usize,
    }
    let frame = |node, index| Frame {
        node,
        index,
        k: 0,
        kids: [0; 8],
        n: 0,
    };
    // Key: (child ids in rank order, zero-filled; own color; mask). Child ids are per level
    // (leaf "ids" are their colors), so each level has its own table.
    type Key = ([u32; 8], u32, u8);
    let mut tables: Vec<FxHashMap<Key, u32>> = vec![FxHashMap::default(); levels];
    let mut leaf_colors: FxHashSet<u32> = FxHashSet::default();
    let mut stack = vec![frame(0, 0)];
    loop {
        let d = stack.len() - 1;
        let f = stack.last_mut().expect("non-empty");
        let mut down = None;
        while f.k < 8 && down.is_none() {
            let k = f.k;
            f.k += 1;
            if let Some((child, off)) = dag.child(d as u32, f.node, k) {
                let index = f.index + off;
                if d + 1 == levels {
                    let c = colors[index as usize];
                    leaf_colors.insert(c);
                    f.kids[f.n] = c;
                    f.n += 1;
                } else {
                    down = Some(frame(child, index));
                }
            }
        }
        if let Some(child) = down {
            stack.push(child);
            continue;
        }
        let f = stack.pop().expect("non-empty");
        let mask = dag.nodes[d].masks[f.node as usize];
        let table = &mut tables[d];
        let next = table.len() as u32;
        let id = *table
            .entry((f.kids, colors[f.index as usize], mask))
            .or_insert_with(|| {
                stats.pointers += f.n as u64;
                next
            });
        match stack.last_mut() {
            Some(p) => {
                p.kids[p.n] = id;
                p.n += 1;
            }
            None => break,
        }
    }
    for (d, t) in tables.iter().enumerate() {
        stats.nodes[d] = t.len() as u64;
    }
    stats.nodes[levels] = leaf_colors.len() as u64;
    let inner: u64 = stats.nodes[..levels].iter().sum();
    stats.bytes = 4 * inner + 4 * stats.pointers + bits_to_bytes(stats.node_count() as u128 * opts.attr_bits as u128);
    Ok(stats)
}

/// The columns of seed Table 2.1 (sizes in bytes).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Table21 {
    /// "DAG voxels": DAG nodes over all levels (leaves implicit).
    pub dag_nodes: u64,
    /// "DAG size": the original geometry-only DAG ([`original_dag_bytes`]).
    pub dag_bytes: u64,
    /// "With offsets": the offset-augmented DAG ([`EncodeOptions::plain`]).
    pub with_offsets_bytes: u64,
    /// Λ: SVO nodes = attribute entries.
    pub svo_nodes: u64,
    /// λ: distinct colors.
    pub distinct_colors: u64,
    /// "A": Λ × `attr_bits`.
    pub attribute_bytes: u64,
    /// "Ae + M": Λ × ⌈log2 λ⌉-bit indices + λ × `attr_bits` material array.
    pub material_bytes: u64,
    /// "PC": the palette compression of §2.4.2 — not implemented yet.
    pub palette_bytes: Option<u64>,
}

/// Seed Table 2.1 for `dag` with `attr_bits`-bit colors (the seed: 24).
pub fn table_2_1_sizes(dag: &Dag, attr_bits: u32) -> Result<Table21, EncodeError> {
    let lambda = dag.svo_node_count() as u128;
    let distinct = dag.distinct_colors() as u64;
    let index_bits = if distinct <= 1 {
        0
    } else {
        64 - (distinct - 1).leading_zeros()
    } as u128;
    Ok(Table21 {
        dag_nodes: dag.dag_node_count(),
        dag_bytes: original_dag_bytes(dag),
        with_offsets_bytes: encode(dag, EncodeOptions::plain())?.size_bytes(),
        svo_nodes: dag.svo_node_count(),
        distinct_colors: distinct,
        attribute_bytes: bits_to_bytes(lambda * attr_bits as u128),
        material_bytes: bits_to_bytes(lambda * index_bits + distinct as u128 * attr_bits as u128),
        palette_bytes: None,
    })
}

/// The geometry columns of seed Table 2.4 (sizes in bytes, colors of `attr_bits`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Comparison {
    pub svo_nodes: u64,
    pub svo_bytes: u64,
    pub psvo_bytes: u64,
    pub cdag: CdagStats,
    pub dag_nodes: u64,
    /// [`EncodeOptions::all`] geometry (attributes not included).
    pub geometry_bytes: u64,
}

/// Seed Table 2.4's structures for `dag` (ESVO is not modelled).
pub fn comparison_sizes(dag: &Dag, cdag: &CdagOptions) -> Result<Comparison, EncodeError> {
    Ok(Comparison {
        svo_nodes: dag.svo_node_count(),
        svo_bytes: svo_bytes(dag, cdag.attr_bits),
        psvo_bytes: psvo_bytes(dag, cdag.attr_bits),
        cdag: cdag_stats(dag, cdag)?,
        dag_nodes: dag.dag_node_count(),
        geometry_bytes: encode(dag, EncodeOptions::all())?.size_bytes(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dag::{Attributes, DagLevel};
    use crate::voxel::GridTransform;

    /// L = 2: a root with children 0 and 7, both the same level-1 node with mask 0b11.
    /// SVO pre-order: root 0, child0 1, its leaves 2 3, child7 4, its leaves 5 6.
    fn tiny() -> Dag {
        Dag {
            levels: 2,
            grid: GridTransform::identity(2),
            nodes: vec![
                DagLevel {
                    masks: vec![0b1000_0001],
                    first: vec![0],
                    children: vec![0, 0],
                    offsets: vec![1, 4],
                    sizes: vec![7],
                },
                DagLevel {
                    masks: vec![0b11],
                    first: vec![0],
                    children: vec![],
                    offsets: vec![],
                    sizes: vec![3],
                },
            ],
            attributes: Attributes {
                colors: vec![5, 5, 1, 9, 5, 1, 9],
                normals: vec![0; 7],
                reflectance: vec![],
            },
            svo_counts: vec![1, 2, 4],
            build_info: "{}".into(),
        }
    }

    fn level_bytes(e: &EncodedDag, d: usize) -> Vec<u8> {
        let p = e.params[d];
        (0..p.data_bytes as usize)
            .map(|a| e.byte(p.data_base, a) as u8)
            .collect()
    }

    #[test]
    fn plain_layout_is_the_offset_augmented_dag() {
        let e = encode(&tiny(), EncodeOptions::plain()).unwrap();
        // Root: mask word, offsets 1 and 4, pointers 0 and 0; level 1: one mask word.
        assert_eq!(&e.words[..5], &[0x81, 1, 4, 0, 0]);
        assert_eq!(e.words[5], 0b11);
        assert_eq!(e.header[..4], [HEADER_MAGIC, 2, 0, 6]);
        assert_eq!(e.size_bytes(), 4 * (6 + 4 + 16));
        assert_eq!(e.child(0, 0, 7), Some((0, 4)));
        assert_eq!(e.child(1, 0, 1), Some((LEAF, 2)));
        assert_eq!(e.child(0, 0, 3), None);
        assert_eq!(original_dag_bytes(&tiny()), 4 + 8 + 4);
    }

    #[test]
    fn all_options_pack_bytes() {
        let e = encode(&tiny(), EncodeOptions::all()).unwrap();
        // Root: mask, offset 4 (1 byte), two 1-byte pointers (byte pointers: 2 bytes beat
        // entropy's 2 one-byte indices + a 4-byte table entry).
        assert_eq!(level_bytes(&e, 0), vec![0x81, 4, 0, 0]);
        assert_eq!(level_bytes(&e, 1), vec![0b11]);
        assert_eq!(e.header[HEADER_WORDS + F_POINTER_MODE], 1);
        assert_eq!(e.child(0, 0, 0), Some((0, 1)));
        assert_eq!(e.child(0, 0, 7), Some((0, 4)));
    }

    #[test]
    fn entropy_types_and_table() {
        // 70 uses of node 0, 2 of node 1, one each of 2..: table = [0, 1] (1-byte types).
        let children: Vec<u32> = std::iter::repeat_n(0, 70).chain([1, 1]).chain(2..10).collect();
        let (index, table, bytes) = entropy_table(&children, 10);
        assert_eq!(table, vec![0, 1]);
        assert_eq!(index[..3], [0, 1, usize::MAX]);
        assert_eq!(bytes, 70 + 2 + 8 + 4 * 8);
        assert_eq!(entropy_index_len(63), Some(1));
        assert_eq!(entropy_index_len(64), Some(2));
        assert_eq!(entropy_index_len((1 << 22) - 1), Some(3));
        assert_eq!(entropy_index_len(1 << 22), None);
        // Only entropy on: node 0, used twice, pays off a table entry (2 + 4 < 8 bytes), so
        // both pointers are type-0 index 0.
        let e = encode(&tiny(), EncodeOptions::from_bits(16)).unwrap();
        let r = &e.header[HEADER_WORDS..][..LEVEL_WORDS];
        assert_eq!((r[F_POINTER_MODE], r[F_TABLE_LEN]), (POINTERS_ENTROPY, 1));
        assert_eq!(e.words[r[F_TABLE_BASE] as usize], 0);
        assert_eq!(level_bytes(&e, 0), vec![0x81, 0, 0, 0, 1, 0, 0, 0, 4, 0, 0, 0, 0, 0]);
        assert_eq!(e.child(0, 0, 7), Some((0, 4)));
    }

    #[test]
    fn offsets_over_32_bits() {
        let mut dag = tiny();
        dag.nodes[0].offsets[1] = (1 << 40) + 4;
        for o in 0..32 {
            let opts = EncodeOptions::from_bits(o);
            let e = encode(&dag, opts).unwrap();
            let width = e.header[HEADER_WORDS + F_OFFSET_BYTES];
            assert_eq!(width, if opts.byte_offsets { 6 } else { 8 }, "{opts:?}");
            assert_eq!(e.child(0, 0, 7), Some((0, (1 << 40) + 4)));
            assert_eq!(e.child(0, 0, 0), Some((0, 1)));
        }
    }

    /// Every record `encode` writes fits its options; a record read under other options
    /// (what a patched flag word would give) does not.
    #[test]
    fn records_fit_their_options() {
        let mut wide = tiny();
        wide.nodes[0].offsets[1] = (1 << 40) + 4;
        for dag in [tiny(), wide] {
            for o in 0..32 {
                let opts = EncodeOptions::from_bits(o);
                let e = encode(&dag, opts).unwrap();
                for d in 0..dag.levels as usize {
                    let r = &e.header[HEADER_WORDS + LEVEL_WORDS * d..][..LEVEL_WORDS];
                    let fits = |opts| {
                        record_fits_options(
                            opts,
                            d + 1 == dag.levels as usize,
                            r[F_MASK_BYTES],
                            r[F_OFFSET_BYTES],
                            r[F_POINTER_MODE],
                        )
                    };
                    assert!(fits(opts), "{opts:?} level {d}: {r:?}");
                    // Claiming 32-bit masks for 8-bit ones (or the reverse) never fits.
                    let flipped = EncodeOptions::from_bits(o ^ EncodeOptions::from_bits(8).bits());
                    assert!(!fits(flipped), "{flipped:?} level {d}: {r:?}");
                }
            }
        }
        let e = encode(&tiny(), EncodeOptions::all()).unwrap();
        let r = &e.header[HEADER_WORDS..][..LEVEL_WORDS];
        assert!(!record_fits_options(
            EncodeOptions::plain(),
            false,
            4,
            r[F_OFFSET_BYTES],
            r[F_POINTER_MODE]
        ));
    }

    #[test]
    fn byte_widths() {
        assert_eq!([0, 1, 255, 256, 65535, 65536].map(bytes_for), [0, 1, 1, 2, 2, 3]);
        assert_eq!(bytes_for(u64::MAX), 8);
        assert_eq!(bytes_for(1 << 32), 5);
    }

    #[test]
    fn headers_are_checked() {
        let e = encode(&tiny(), EncodeOptions::all()).unwrap();
        assert!(EncodedDag::from_parts(e.header.clone(), e.words.clone()).is_ok());
        let mut h = e.header.clone();
        h[0] ^= 1;
        assert!(EncodedDag::from_parts(h, e.words.clone()).is_err());
        let mut h = e.header.clone();
        h[HEADER_WORDS + F_DATA_BYTES] = 1000;
        assert!(EncodedDag::from_parts(h, e.words.clone()).is_err());
        assert!(EncodedDag::from_parts(e.header.clone(), vec![]).is_err());
    }

    #[test]
    fn generic_query_matches_on_the_tiny_dag() {
        let dag = tiny();
        for o in 0..32 {
            let (e, addr) = encode_mapped(&dag, EncodeOptions::from_bits(o)).unwrap();
            assert_eq!(addr[1], vec![0]);
            for (x, y, z, l) in [
                (0, 0, 0, 2),
                (1, 0, 0, 2),
                (3, 3, 3, 2),
                (2, 2, 2, 2),
                (1, 1, 1, 1),
                (0, 0, 0, 0),
            ] {
                let want = dag.query(x, y, z, l);
                assert_eq!(
                    crate::dag::query::query(&e, x, y, z, l).map(|h| h.index),
                    want.map(|h| h.index)
                );
            }
        }
    }

    #[test]
    fn cdag_of_the_tiny_dag() {
        let s = cdag_stats(&tiny(), &CdagOptions::default()).unwrap();
        // Both level-1 subtrees have leaves (1, 9) and color 5: merged.
        assert_eq!(s.nodes, vec![1, 1, 2]);
        assert_eq!(s.pointers, 4);
        assert_eq!(s.bytes, 4 * 2 + 4 * 4 + 4 * 3);
        let e = cdag_stats(
            &tiny(),
            &CdagOptions {
                max_svo_nodes: 6,
                ..Default::default()
            },
        );
        assert_eq!(e, Err(EncodeError::TooLarge { svo_nodes: 7, limit: 6 }));
        assert_eq!(svo_bytes(&tiny(), 24), 3 * 5 + 7 * 3);
        assert_eq!(psvo_bytes(&tiny(), 12), 3 + (7 * 12_u64).div_ceil(8));
    }
}
