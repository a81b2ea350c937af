"""A binary min-heap over cell indices with decrease-key, for the compiled marches.

Arrays: ``heap_cell`` (cells in heap order), ``heap_key`` (their keys, kept in the heap so
that sifting touches only the heap's own memory), ``heap_pos`` (each cell's place in the
heap) and ``heap_size`` (a one-element array). Equal keys are ordered by cell index, so a
march visits cells in the same order on every run.

:func:`push_or_decrease` and :func:`pop` keep ``heap_pos`` at -1 for cells not in the heap
(the array starts filled with -1). A march that knows from its own cell states whether a
cell is in the heap calls :func:`push` and :func:`decrease` instead; then ``heap_pos`` is
only read for cells in the heap and needs no initialisation.
"""

from fml_drake._jit import njit


@njit(cache=True)
def sift_up(heap_cell, heap_key, heap_pos, p):
    cell = heap_cell[p]
    key = heap_key[p]
    while p > 0:
        parent = (p - 1) >> 1
        pk = heap_key[parent]
        # Ties broken by cell index so the march order is fully deterministic.
        if pk < key or (pk == key and heap_cell[parent] < cell):
            break
        heap_cell[p] = heap_cell[parent]
        heap_key[p] = pk
        heap_pos[heap_cell[p]] = p
        p = parent
    heap_cell[p] = cell
    heap_key[p] = key
    heap_pos[cell] = p


@njit(cache=True)
def sift_down(heap_cell, heap_key, heap_pos, size, p):
    cell = heap_cell[p]
    key = heap_key[p]
    while True:
        child = 2 * p + 1
        if child >= size:
            break
        right = child + 1
        if right < size and (heap_key[right] < heap_key[child] or
                             (heap_key[right] == heap_key[child] and heap_cell[right] < heap_cell[child])):
            child = right
        ck = heap_key[child]
        if ck > key or (ck == key and heap_cell[child] > cell):
            break
        heap_cell[p] = heap_cell[child]
        heap_key[p] = ck
        heap_pos[heap_cell[p]] = p
        p = child
    heap_cell[p] = cell
    heap_key[p] = key
    heap_pos[cell] = p


@njit(cache=True)
def push(heap_cell, heap_key, heap_pos, heap_size, cell, key):
    """Insert a cell that is not in the heap."""
    p = heap_size[0]
    heap_size[0] += 1
    heap_cell[p] = cell
    heap_key[p] = key
    heap_pos[cell] = p
    sift_up(heap_cell, heap_key, heap_pos, p)


@njit(cache=True)
def decrease(heap_cell, heap_key, heap_pos, cell, key):
    """Lower the key of a cell in the heap (a larger key is ignored)."""
    p = heap_pos[cell]
    if key < heap_key[p]:
        heap_key[p] = key
        sift_up(heap_cell, heap_key, heap_pos, p)


@njit(cache=True)
def push_or_decrease(heap_cell, heap_key, heap_pos, heap_size, cell, key):
    if heap_pos[cell] < 0:
        push(heap_cell, heap_key, heap_pos, heap_size, cell, key)
    else:
        decrease(heap_cell, heap_key, heap_pos, cell, key)


@njit(cache=True)
def pop(heap_cell, heap_key, heap_pos, heap_size):
    cell = heap_cell[0]
    heap_pos[cell] = -1
    heap_size[0] -= 1
    size = heap_size[0]
    if size > 0:
        heap_cell[0] = heap_cell[size]
        heap_key[0] = heap_key[size]
        heap_pos[heap_cell[0]] = 0
        sift_down(heap_cell, heap_key, heap_pos, size, 0)
    return cell
