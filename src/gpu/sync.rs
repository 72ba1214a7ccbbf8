//! Hazard tracking for the frame recorder: each buffer range's and image subresource's last
//! access, and the synchronization2 barriers a new access needs (read after write, write
//! after read or write, layout transitions). Pure bookkeeping: it records nothing itself.

use ash::vk;
use rustc_hash::FxHashMap;

use super::command::Scope;

fn union(a: Scope, b: Scope) -> Scope {
    Scope::new(a.stage | b.stage, a.access | b.access)
}

fn is_none(s: Scope) -> bool {
    s.stage.is_empty()
}

/// Whether `seen` already covers every stage and access of `s`.
fn covers(seen: Scope, s: Scope) -> bool {
    seen.stage.contains(s.stage) && seen.access.contains(s.access)
}

/// The access kinds that write memory.
pub fn write_access(a: vk::AccessFlags2) -> vk::AccessFlags2 {
    a & (vk::AccessFlags2::SHADER_STORAGE_WRITE
        | vk::AccessFlags2::SHADER_WRITE
        | vk::AccessFlags2::TRANSFER_WRITE
        | vk::AccessFlags2::COLOR_ATTACHMENT_WRITE
        | vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_WRITE
        | vk::AccessFlags2::HOST_WRITE
        | vk::AccessFlags2::MEMORY_WRITE)
}

/// One command's use of a resource.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Use {
    pub scope: Scope,
    pub reads: bool,
    pub writes: bool,
}

#[derive(Clone, Copy, Debug)]
struct State {
    /// Union of the writes since the last barrier that ordered them.
    write: Scope,
    /// Reads since the last write.
    reads: Scope,
    /// The scopes the last write has been made visible to.
    visible: Scope,
}

impl State {
    const FRESH: State = State {
        write: Scope::NONE,
        reads: Scope::NONE,
        visible: Scope::NONE,
    };

    /// The dependency `u` needs after this state, as (src, dst), or None.
    fn hazard(&self, u: Use) -> Option<(Scope, Scope)> {
        let mut src = Scope::NONE;
        if !is_none(self.write) && (u.writes || (u.reads && !covers(self.visible, u.scope))) {
            src = union(src, self.write);
        }
        if u.writes && !is_none(self.reads) {
            // Write after read: an execution dependency on the readers.
            src = union(src, Scope::new(self.reads.stage, vk::AccessFlags2::NONE));
        }
        (!is_none(src)).then_some((src, u.scope))
    }

    fn apply(&mut self, u: Use, synced: bool) {
        if u.writes {
            *self = State {
                write: u.scope,
                reads: Scope::NONE,
                visible: Scope::NONE,
            };
        } else {
            self.reads = union(self.reads, u.scope);
            if synced {
                self.visible = union(self.visible, u.scope);
            }
        }
    }
}

/// A buffer barrier to record.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BufferBarrier {
    pub buffer: vk::Buffer,
    pub offset: u64,
    pub size: u64,
    pub src: Scope,
    pub dst: Scope,
}

/// An image barrier (a layout transition when old != new) of mip levels `mips`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImageBarrier {
    pub image: vk::Image,
    pub aspect: vk::ImageAspectFlags,
    pub mips: (u32, u32),
    pub old: vk::ImageLayout,
    pub new: vk::ImageLayout,
    pub src: Scope,
    pub dst: Scope,
}

#[derive(Clone, Debug)]
struct ImageState {
    aspect: vk::ImageAspectFlags,
    /// Per mip level: layout and access state.
    levels: Vec<(vk::ImageLayout, State)>,
}

/// The last access of every resource a frame has touched.
#[derive(Default)]
pub struct Tracker {
    buffers: FxHashMap<vk::Buffer, Vec<(u64, u64, State)>>,
    images: FxHashMap<vk::Image, ImageState>,
}

impl Tracker {
    /// Notes `u` of `size` bytes from `offset` of `buffer`; returns the barrier it needs.
    pub fn buffer(&mut self, buffer: vk::Buffer, offset: u64, size: u64, u: Use) -> Option<BufferBarrier> {
        let end = offset.saturating_add(size);
        let entries = self.buffers.entry(buffer).or_default();
        let mut need: Option<(Scope, Scope)> = None;
        for (o, s, st) in entries.iter() {
            if *o < end
                && offset < o.saturating_add(*s)
                && let Some((src, dst)) = st.hazard(u)
            {
                need = Some(match need {
                    Some((a, d)) => (union(a, src), union(d, dst)),
                    None => (src, dst),
                });
            }
        }
        let synced = need.is_some();
        let mut exact = false;
        entries.retain_mut(|(o, s, st)| {
            let overlaps = *o < end && offset < o.saturating_add(*s);
            if !overlaps {
                return true;
            }
            let covered = offset <= *o && o.saturating_add(*s) <= end;
            if *o == offset && *s == size {
                exact = true;
                st.apply(u, synced);
                return true;
            }
            if u.writes && covered {
                return false;
            }
            if u.writes {
                // Partly overwritten: later readers of the rest wait for both writes.
                st.write = union(st.write, u.scope);
                st.reads = Scope::NONE;
                st.visible = Scope::NONE;
            } else {
                st.apply(u, synced);
            }
            true
        });
        if !exact {
            let mut st = State::FRESH;
            st.apply(u, synced);
            entries.push((offset, size, st));
        }
        need.map(|(src, dst)| BufferBarrier {
            buffer,
            offset,
            size,
            src,
            dst,
        })
    }

    /// Tells the tracker the layout an image is in before the frame touches it (default:
    /// UNDEFINED, for images made for the frame).
    pub fn image_state(&mut self, image: vk::Image, aspect: vk::ImageAspectFlags, mips: u32, layout: vk::ImageLayout) {
        self.images.insert(
            image,
            ImageState {
                aspect,
                levels: vec![(layout, State::FRESH); mips.max(1) as usize],
            },
        );
    }

    /// The layout mip `level` of `image` is in now (as recorded so far).
    pub fn layout(&self, image: vk::Image, level: u32) -> Option<vk::ImageLayout> {
        self.images.get(&image)?.levels.get(level as usize).map(|l| l.0)
    }

    /// Every image the frame touched and the layout of its first mip level at the end.
    pub fn image_layouts(&self) -> impl Iterator<Item = (vk::Image, vk::ImageLayout)> + '_ {
        self.images.iter().map(|(&i, s)| (i, s.levels[0].0))
    }

    /// Notes `u` of mips `mips` of `image` in `layout`; returns the barriers it needs, one
    /// per run of mip levels that need the same one.
    pub fn image(
        &mut self,
        image: vk::Image,
        aspect: vk::ImageAspectFlags,
        mips: (u32, u32),
        layout: vk::ImageLayout,
        u: Use,
    ) -> Vec<ImageBarrier> {
        let st = self.images.entry(image).or_insert_with(|| ImageState {
            aspect,
            levels: vec![(vk::ImageLayout::UNDEFINED, State::FRESH); mips.1.max(1) as usize],
        });
        if st.levels.len() < mips.1 as usize {
            st.levels
                .resize(mips.1 as usize, (vk::ImageLayout::UNDEFINED, State::FRESH));
        }
        let mut out: Vec<ImageBarrier> = Vec::new();
        for level in mips.0..mips.1 {
            let (old, state) = &mut st.levels[level as usize];
            let barrier = if *old != layout {
                // A transition is a write: it waits for every earlier access, and later
                // accesses outside `u.scope` wait for it.
                let src = union(state.write, Scope::new(state.reads.stage, vk::AccessFlags2::NONE));
                let b = (src, u.scope, *old);
                *old = layout;
                *state = State {
                    write: Scope::new(u.scope.stage, vk::AccessFlags2::NONE),
                    reads: Scope::NONE,
                    visible: u.scope,
                };
                state.apply(u, true);
                if u.writes {
                    state.write = union(state.write, Scope::new(u.scope.stage, vk::AccessFlags2::NONE));
                }
                Some(b)
            } else {
                let h = state.hazard(u);
                state.apply(u, h.is_some());
                h.map(|(s, d)| (s, d, layout))
            };
            if let Some((src, dst, old)) = barrier {
                match out.last_mut() {
                    Some(b) if b.mips.1 == level && b.src == src && b.dst == dst && b.old == old => b.mips.1 += 1,
                    _ => out.push(ImageBarrier {
                        image,
                        aspect: st.aspect,
                        mips: (level, level + 1),
                        old,
                        new: layout,
                        src,
                        dst,
                    }),
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const R: Use = Use {
        scope: Scope::COMPUTE_READ,
        reads: true,
        writes: false,
    };
    const W: Use = Use {
        scope: Scope::COMPUTE_WRITE,
        reads: false,
        writes: true,
    };
    const FILL: Use = Use {
        scope: Scope::CLEAR_WRITE,
        reads: false,
        writes: true,
    };

    #[test]
    fn read_after_write_needs_one_barrier_and_reads_after_it_none() {
        let mut t = Tracker::default();
        let b = vk::Buffer::null();
        assert!(t.buffer(b, 0, 64, R).is_none(), "a first read waits for nothing");
        assert!(t.buffer(b, 0, 64, R).is_none(), "read after read");
        let war = t.buffer(b, 0, 64, W).expect("write after read");
        assert_eq!(war.src.access, vk::AccessFlags2::NONE);
        let raw = t.buffer(b, 0, 64, R).expect("read after write");
        assert_eq!((raw.src, raw.dst), (Scope::COMPUTE_WRITE, Scope::COMPUTE_READ));
        assert!(t.buffer(b, 0, 64, R).is_none(), "already visible");
        let ind = Use {
            scope: Scope::INDIRECT_READ,
            reads: true,
            writes: false,
        };
        assert!(
            t.buffer(b, 0, 64, ind).is_some(),
            "visible to compute, not yet to indirect reads"
        );
    }

    #[test]
    fn disjoint_ranges_do_not_wait_and_partial_writes_are_remembered() {
        let mut t = Tracker::default();
        let b = vk::Buffer::null();
        assert!(t.buffer(b, 0, 16, FILL).is_none());
        assert!(t.buffer(b, 16, 16, W).is_none(), "another range");
        let r = t.buffer(b, 0, 32, R).expect("reads both writes");
        assert_eq!(r.src, union(Scope::CLEAR_WRITE, Scope::COMPUTE_WRITE));
        // A write over half of a range still makes a later read of the other half wait.
        let mut t = Tracker::default();
        t.buffer(b, 0, 32, FILL);
        t.buffer(b, 0, 16, W).expect("write after write");
        let r = t.buffer(b, 16, 16, R).expect("the fill is not yet visible");
        assert!(r.src.stage.contains(vk::PipelineStageFlags2::ALL_TRANSFER));
    }

    #[test]
    fn images_transition_once_and_then_sync_like_buffers() {
        let mut t = Tracker::default();
        let i = vk::Image::null();
        let color = vk::ImageAspectFlags::COLOR;
        let general = vk::ImageLayout::GENERAL;
        let w = t.image(i, color, (0, 1), general, W);
        assert_eq!(w.len(), 1);
        assert_eq!((w[0].old, w[0].new), (vk::ImageLayout::UNDEFINED, general));
        let r = t.image(i, color, (0, 1), general, R);
        assert_eq!(r.len(), 1, "read after write");
        assert!(t.image(i, color, (0, 1), general, R).is_empty());
        let ro = vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL;
        let frag = Use {
            scope: Scope::FRAGMENT_READ,
            reads: true,
            writes: false,
        };
        let tr = t.image(i, color, (0, 1), ro, frag);
        assert_eq!((tr[0].old, tr[0].new), (general, ro));
        assert_eq!(t.layout(i, 0), Some(ro));
        // Mips that need the same barrier share one.
        let mut t = Tracker::default();
        t.image_state(i, color, 4, general);
        let b = t.image(i, color, (0, 4), ro, frag);
        assert_eq!(b.len(), 1);
        assert_eq!(b[0].mips, (0, 4));
    }
}
