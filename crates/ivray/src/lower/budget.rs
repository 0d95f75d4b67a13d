//! Upper bounds of what a subgraph expands to, computed once per node (memoised, so a DAG with
//! wide `USE` fan-out costs its node count, not its path count). The traversal checks them
//! before expanding anything, and uses [`Est::effect`] to skip Separators that can change
//! nothing outside themselves.

use super::fields::View;
use super::kinds::{self, resolve, Kind, Resolved};
use super::LowerError;
use inventor::{Document, NodeId};

/// Deepest path the traversal follows (nesting plus `USE` chains).
pub(crate) const MAX_DEPTH: usize = 1000;

/// What a node's subgraph amounts to, at most.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Est {
    /// Instances it can emit (surface shape visits).
    pub instances: u64,
    /// Node visits the traversal makes in it.
    pub visits: u64,
    /// True when it contains something whose effect outlives a Separator: a shape (drawn or
    /// warned about), a camera, an Environment or a texture.
    pub effect: bool,
}

impl Est {
    fn add(&mut self, o: Est) {
        self.instances = self.instances.saturating_add(o.instances);
        self.visits = self.visits.saturating_add(o.visits);
        self.effect |= o.effect;
    }

    fn times(self, n: u64) -> Est {
        Est {
            instances: self.instances.saturating_mul(n),
            visits: self.visits.saturating_mul(n),
            effect: self.effect && n > 0,
        }
    }
}

/// The raw whichChild of a Switch: −1 when ignored (spec §4.2.3).
pub(crate) fn which_child(v: &View) -> i32 {
    if v.ignored("whichChild") {
        -1
    } else {
        v.i32_or("whichChild", -1)
    }
}

/// Number of copies of an Array: n1·n2·n3, each at least 0.
pub(crate) fn array_counts(v: &View) -> [u64; 3] {
    ["numElements1", "numElements2", "numElements3"].map(|n| v.i32_or(n, 1).max(0) as u64)
}

/// Memoised estimates over one document.
pub(crate) struct Estimator<'a> {
    doc: &'a Document,
    memo: Vec<Option<Est>>,
    on_path: Vec<bool>,
}

impl<'a> Estimator<'a> {
    pub fn new(doc: &'a Document) -> Self {
        Estimator {
            doc,
            memo: vec![None; doc.nodes.len()],
            on_path: vec![false; doc.nodes.len()],
        }
    }

    /// The estimate of a node already computed by [`Estimator::of`].
    pub fn get(&self, id: NodeId) -> Est {
        self.memo.get(id.index()).copied().flatten().unwrap_or(Est {
            instances: 0,
            visits: 1,
            effect: true,
        })
    }

    /// The estimate for a list of sibling nodes traversed in order.
    pub fn of_list(&mut self, ids: &[NodeId], depth: usize) -> Result<Est, LowerError> {
        let mut e = Est::default();
        for &id in ids {
            e.add(self.of(id, depth)?);
        }
        Ok(e)
    }

    /// The estimate of one node.
    ///
    /// # Errors
    /// [`LowerError::Cycle`] for a node that contains itself, [`LowerError::TooDeep`].
    pub fn of(&mut self, id: NodeId, depth: usize) -> Result<Est, LowerError> {
        let i = id.index();
        if i >= self.memo.len() {
            return Ok(Est::default());
        }
        if let Some(e) = self.memo[i] {
            return Ok(e);
        }
        if depth > MAX_DEPTH {
            return Err(LowerError::TooDeep { limit: MAX_DEPTH });
        }
        if self.on_path[i] {
            let node = &self.doc.nodes[i];
            return Err(LowerError::Cycle {
                class: node.class.to_string(),
                name: node.name().map(str::to_string),
            });
        }
        self.on_path[i] = true;
        let r = self.compute(id, depth);
        self.on_path[i] = false;
        let e = r?;
        self.memo[i] = Some(e);
        Ok(e)
    }

    fn parts(&mut self, v: &View, names: &[&str], depth: usize) -> Result<Est, LowerError> {
        let ids: Vec<NodeId> = names.iter().filter_map(|n| v.node(n)).collect();
        self.of_list(&ids, depth)
    }

    fn compute(&mut self, id: NodeId, depth: usize) -> Result<Est, LowerError> {
        let d = depth + 1;
        let one = Est {
            instances: 0,
            visits: 1,
            effect: false,
        };
        let (v, kind) = match resolve(self.doc, id) {
            Resolved::Nothing => return Ok(one),
            Resolved::AlternateRep(alt) => {
                let mut e = one;
                e.add(self.of(alt, d)?);
                return Ok(e);
            }
            Resolved::Node(v, k) => (v, k),
        };
        let mut e = one;
        let children = &v.node.children;
        match kind {
            Kind::Separator => {
                let inner = self.of_list(children, d)?;
                // The traversal skips a Separator that cannot affect anything outside.
                if inner.effect {
                    e.add(inner);
                }
            }
            Kind::TransformSeparator
            | Kind::Group
            | Kind::WwwInline
            | Kind::Other { group: true } => {
                e.add(self.of_list(children, d)?);
                if kind == Kind::WwwInline && children.is_empty() {
                    if let Some(alt) = v.node("alternateRep") {
                        e.add(self.of(alt, d)?);
                    }
                }
            }
            Kind::Lod => {
                if let Some(&c) = children.first() {
                    e.add(self.of(c, d)?);
                }
            }
            Kind::Switch => {
                let w = which_child(&v);
                if w == -3 {
                    e.add(self.of_list(children, d)?);
                } else if w == -2 {
                    // The inherited value is known only during traversal: take the largest.
                    let mut best = Est::default();
                    for &c in children {
                        let ce = self.of(c, d)?;
                        best.instances = best.instances.max(ce.instances);
                        best.visits = best.visits.max(ce.visits);
                        best.effect |= ce.effect;
                    }
                    e.add(best);
                } else if w >= 0 {
                    if let Some(&c) = children.get(w as usize) {
                        e.add(self.of(c, d)?);
                    }
                }
            }
            Kind::Array => {
                let [a, b, c] = array_counts(&v);
                let n = a.saturating_mul(b).saturating_mul(c);
                let inner = self.of_list(children, d)?;
                if inner.effect {
                    e.add(inner.times(n));
                }
            }
            Kind::MultipleCopy => {
                let n = v.mmatrix("matrix").len() as u64;
                let inner = self.of_list(children, d)?;
                if inner.effect {
                    e.add(inner.times(n));
                }
            }
            Kind::ShapeKit => {
                let mut inner = self.parts(&v, kinds::SHAPE_KIT_PARTS, d)?;
                if let Some(s) = kinds::kit_shape(&v) {
                    inner.add(self.of(s, d)?);
                } else if kinds::kit_default_cube(&v) {
                    inner.add(Est {
                        instances: 1,
                        visits: 1,
                        effect: true,
                    });
                }
                if inner.effect {
                    e.add(inner);
                }
            }
            Kind::SeparatorKit | Kind::WrapperKit | Kind::SceneKit => {
                let inner = self.parts(&v, kinds::kit_parts(kind), d)?;
                if inner.effect {
                    e.add(inner);
                }
            }
            Kind::LightKit | Kind::CameraKit | Kind::AppearanceKit => {
                e.add(self.parts(&v, kinds::kit_parts(kind), d)?);
            }
            Kind::NodeKitListPart => {
                e.add(self.of_list(&kinds::list_part_children(&v), d)?);
            }
            k if k.is_surface() => {
                e.instances = 1;
                e.effect = true;
            }
            Kind::NonSurface | Kind::Text2 | Kind::Camera | Kind::Environment | Kind::Texture => {
                e.effect = true;
            }
            _ => {}
        }
        Ok(e)
    }
}
