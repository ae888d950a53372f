//! Nearest-neighbour search over a fixed cloud, with `kiddo`'s immutable k-d tree.

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// A k-d tree over a cloud's points; items are indices into that cloud.
pub struct Tree {
    tree: ImmutableKdTree<f64, 3>,
    len: usize,
}

impl std::fmt::Debug for Tree {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tree").field("len", &self.len).finish()
    }
}

/// A cloud the tree cannot index.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TreeError {
    /// No points.
    #[error("the cloud is empty")]
    Empty,
    /// More points than the tree's 32-bit indices hold.
    #[error("the cloud has {0} points, more than a tree indexes")]
    TooLarge(usize),
}

impl Tree {
    /// Builds the tree over `points`.
    pub fn new(points: &[[f64; 3]]) -> Result<Self, TreeError> {
        if points.is_empty() {
            return Err(TreeError::Empty);
        }
        let tree = ImmutableKdTree::new_from_slice(points).map_err(|_| TreeError::TooLarge(points.len()))?;
        Ok(Self { tree, len: points.len() })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: an empty cloud is refused at construction.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The nearest point to `q`: its index and the distance, m.
    pub fn nearest(&self, q: &[f64; 3]) -> (usize, f64) {
        let r = self.tree.query(q).nearest_one::<SquaredEuclidean<f64>>().execute();
        (r.item as usize, r.distance.sqrt())
    }

    /// The `k` nearest points to `q`, nearest first: indices and distances, m.
    pub fn nearest_k(&self, q: &[f64; 3], k: NonZeroUsize, out: &mut Vec<(usize, f64)>) {
        out.clear();
        let found = self.tree.query(q).nearest_n::<SquaredEuclidean<f64>>(k).execute();
        out.extend(found.iter().map(|r| (r.item as usize, r.distance.sqrt())));
    }

    /// [`Tree::nearest`] for many queries at once, on all cores; results in query order.
    pub fn nearest_all(&self, queries: &[[f64; 3]]) -> Vec<(usize, f64)> {
        let results = self.tree.query_batch(queries).nearest_one::<SquaredEuclidean<f64>>().execute();
        (0..queries.len()).map(|i| (results[i].item as usize, results[i].distance.sqrt())).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_nearest_points() {
        let points: Vec<[f64; 3]> = (0..100).map(|i| [i as f64, 0.0, 0.0]).collect();
        let tree = Tree::new(&points).expect("tree");
        assert_eq!(tree.nearest(&[41.3, 0.4, 0.0]).0, 41);
        let mut out = Vec::new();
        tree.nearest_k(&[10.2, 0.0, 0.0], NonZeroUsize::new(3).expect("3"), &mut out);
        assert_eq!(out.iter().map(|r| r.0).collect::<Vec<_>>(), vec![10, 11, 9]);
        let all = tree.nearest_all(&[[0.1, 0.0, 0.0], [99.9, 3.0, 4.0]]);
        assert_eq!(all[0].0, 0);
        assert_eq!(all[1].0, 99);
        assert!((all[1].1 - (0.81f64 + 25.0).sqrt()).abs() < 1e-12);
        assert_eq!(Tree::new(&[]).err(), Some(TreeError::Empty));
    }
}
