; A three-high stack: blocks a, b, c stand apart; the goal is a on b on c.
; Optimal: 4 actions (b onto c, a onto b).
(define (problem stack3)
  (:domain tabletop)
  (:objects
    fetch - robot
    table - surface
    a b c - movable
    table-q1 table-q2 table-q3 - pose-symbol
    block table-top - geometry-symbol)
  (:init
    (handempty fetch)
    (geom table table-top)
    (geom a block)
    (geom b block)
    (geom c block)
    (flat-top block)
    (pose-on table-q1 table)
    (pose-on table-q2 table)
    (pose-on table-q3 table)
    (on a table) (pose a table-q1)
    (clear a)
    (on b table) (pose b table-q2)
    (clear b)
    (on c table) (pose c table-q3)
    (clear c))
  (:goal (and
    (on c table)
    (on b c)
    (on a b))))
