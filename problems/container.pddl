; Two objects into a container: a mug and a can go into the bin on the table. A book lies on the
; can, so it must be moved off first (anywhere: the goal does not say where it ends).
; Optimal: 6 actions (mug in: 2; book off: 2; can in: 2).
(define (problem container)
  (:domain tabletop)
  (:objects
    fetch - robot
    table - surface
    bin - container
    mug can book - movable
    q-mug q-can q-spare bin-q1 bin-q2 - pose-symbol
    tabletop bin-box mug-shape can-shape book-shape - geometry-symbol)
  (:init
    (handempty fetch)
    (geom table tabletop) (geom bin bin-box)
    (geom mug mug-shape) (geom can can-shape) (geom book book-shape)
    (flat-top can-shape) (flat-top book-shape)
    (on bin table)
    (pose-on q-mug table) (pose-on q-can table) (pose-on q-spare table)
    (pose-in bin-q1 bin) (pose-in bin-q2 bin)
    (on mug table) (pose mug q-mug) (clear mug)
    (on can table) (pose can q-can)
    (on book can) (clear book)
    (free q-spare) (free bin-q1) (free bin-q2))
  (:goal (and (in mug bin) (in can bin)))
)
