//! The one fixed-capacity container of the planning cycle, shared by both local planners, the
//! navigator and the global-planner link.

/// A vector whose capacity is fixed at construction: `push` beyond it is refused instead of
/// reallocating, so a buffer sized at start-up never touches the heap again.
///
/// A clone has the same capacity (a derived `Clone` of a `Vec` keeps only the length), so a
/// cloned planner, or the copies a triple buffer makes of its initial value, accept as many
/// items as the original.
#[derive(Debug)]
pub struct FixedVec<T> {
    items: Vec<T>,
    // Kept apart from `items.capacity()`, which may exceed the request (and always does for
    // zero-sized items).
    capacity: usize,
}

impl<T> FixedVec<T> {
    /// An empty vector holding at most `capacity` items (allocates once, here).
    pub fn with_capacity(capacity: usize) -> Self {
        Self { items: Vec::with_capacity(capacity), capacity }
    }

    /// Appends `item`; gives it back if the vector is full.
    #[inline]
    pub fn push(&mut self, item: T) -> Result<(), T> {
        if self.items.len() < self.capacity {
            self.items.push(item);
            Ok(())
        } else {
            Err(item)
        }
    }

    /// Removes every item (keeps the capacity).
    #[inline]
    pub fn clear(&mut self) {
        self.items.clear();
    }

    /// Number of items.
    #[inline]
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// True if empty.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// True if full.
    #[inline]
    pub fn is_full(&self) -> bool {
        self.items.len() == self.capacity
    }

    /// The fixed capacity.
    #[inline]
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Removes and returns the last item.
    #[inline]
    pub fn pop(&mut self) -> Option<T> {
        self.items.pop()
    }

    /// Shortens to `len` items.
    #[inline]
    pub fn truncate(&mut self, len: usize) {
        self.items.truncate(len);
    }

    /// The items.
    #[inline]
    pub fn as_slice(&self) -> &[T] {
        &self.items
    }

    /// The items, mutably.
    #[inline]
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.items
    }

    /// Last item.
    #[inline]
    pub fn last_mut(&mut self) -> Option<&mut T> {
        self.items.last_mut()
    }

    /// Keeps the items for which `f` is true, in order.
    pub fn retain(&mut self, f: impl FnMut(&T) -> bool) {
        self.items.retain(f);
    }
}

impl<T: Clone> FixedVec<T> {
    /// Replaces the contents with a copy of `other`, truncated to the capacity; false if
    /// truncated.
    pub fn copy_from(&mut self, other: &[T]) -> bool {
        self.items.clear();
        let n = other.len().min(self.capacity);
        self.items.extend_from_slice(&other[..n]);
        n == other.len()
    }
}

impl<T: Clone> Clone for FixedVec<T> {
    fn clone(&self) -> Self {
        let mut copy = Self::with_capacity(self.capacity);
        copy.items.extend_from_slice(&self.items);
        copy
    }

    // Reuses the existing buffer when it is large enough, so assigning never allocates.
    fn clone_from(&mut self, source: &Self) {
        if self.items.capacity() < source.capacity {
            *self = source.clone();
        } else {
            self.capacity = source.capacity;
            self.items.clear();
            self.items.extend_from_slice(&source.items);
        }
    }
}

/// Equal items; the capacity is not compared.
impl<T: PartialEq> PartialEq for FixedVec<T> {
    fn eq(&self, other: &Self) -> bool {
        self.items == other.items
    }
}

impl<T> core::ops::Deref for FixedVec<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &self.items
    }
}

impl<T> core::ops::DerefMut for FixedVec<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        &mut self.items
    }
}

impl<'a, T> IntoIterator for &'a FixedVec<T> {
    type Item = &'a T;
    type IntoIter = core::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.items.iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_vec_refuses_to_grow() {
        let mut v = FixedVec::with_capacity(2);
        assert!(v.push(1).is_ok());
        assert!(v.push(2).is_ok());
        assert_eq!(v.push(3), Err(3));
        assert_eq!(v.as_slice(), &[1, 2]);
        v.clear();
        assert!(v.is_empty());
        assert_eq!(v.capacity(), 2);
    }

    #[test]
    fn a_clone_accepts_pushes_up_to_the_original_capacity() {
        let mut original = FixedVec::with_capacity(8);
        original.push(1u32).unwrap();
        original.push(2).unwrap();
        let mut copy = original.clone();
        assert_eq!(copy.capacity(), 8);
        for i in 3..=8 {
            assert_eq!(copy.push(i), Ok(()), "push {i} into the clone");
        }
        assert_eq!(copy.push(9), Err(9));
        assert_eq!(copy.as_slice(), &[1, 2, 3, 4, 5, 6, 7, 8]);
        assert_eq!(original.as_slice(), &[1, 2]);
    }

    #[test]
    fn clone_from_keeps_the_source_capacity_and_items() {
        let mut source = FixedVec::with_capacity(4);
        source.push('a').unwrap();
        let mut target = FixedVec::with_capacity(1);
        target.clone_from(&source);
        assert_eq!(target.capacity(), 4);
        assert_eq!(target.as_slice(), &['a']);
        for c in ['b', 'c', 'd'] {
            assert_eq!(target.push(c), Ok(()));
        }
        assert!(target.is_full());
    }

    #[test]
    fn zero_sized_items_respect_the_requested_capacity() {
        let mut v = FixedVec::with_capacity(1);
        assert_eq!(v.push(()), Ok(()));
        assert_eq!(v.push(()), Err(()));
    }

    #[test]
    fn copy_from_truncates_to_the_capacity_and_says_so() {
        let mut v = FixedVec::with_capacity(2);
        assert!(v.copy_from(&[1, 2]));
        assert!(!v.copy_from(&[3, 4, 5]));
        assert_eq!(v.as_slice(), &[3, 4]);
    }
}
