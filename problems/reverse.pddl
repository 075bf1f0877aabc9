; Reversing a stack: a on b on c becomes c on b on a.
; Optimal: 6 actions (every block moves once, two actions a move).
(define (problem reverse)
  (:domain tabletop)
  (:objects
    fetch - robot
    table - surface
    c b a - movable
    table-q1 table-q2 table-q3 - pose-symbol
    block table-top - geometry-symbol)
  (:init
    (handempty fetch)
    (geom table table-top)
    (geom c block)
    (geom b block)
    (geom a block)
    (flat-top block)
    (pose-on table-q1 table)
    (pose-on table-q2 table)
    (pose-on table-q3 table)
    (on c table) (pose c table-q1)
    (on b c)
    (on a b)
    (clear a)
    (free table-q2)
    (free table-q3))
  (:goal (and
    (on a table)
    (on b a)
    (on c b))))
