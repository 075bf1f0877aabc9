; The seed paper's demonstration (Sui et al.): two spray bottles and a watering pot stand on the
; table; the goal scene moves each to a new pose on the table (the pot last, as in the paper's
; plan, because its goal slot is occupied by spray bottle 1 at the start).
(define (problem seed)
  (:domain tabletop)
  (:objects
    fetch - robot
    table - surface
    spray1 spray2 pot - movable
    q-spray1 q-spray2 q-pot q-left q-right - pose-symbol
    spray-bottle watering-pot tabletop - geometry-symbol)
  (:init
    (handempty fetch)
    (geom table tabletop)
    (geom spray1 spray-bottle) (geom spray2 spray-bottle) (geom pot watering-pot)
    (pose-on q-spray1 table) (pose-on q-spray2 table) (pose-on q-pot table)
    (pose-on q-left table) (pose-on q-right table)
    (on spray1 table) (pose spray1 q-spray1) (clear spray1)
    (on spray2 table) (pose spray2 q-spray2) (clear spray2)
    (on pot table) (pose pot q-pot) (clear pot)
    (free q-left) (free q-right))
  (:goal (and
    (on spray1 table) (pose spray1 q-left)
    (on spray2 table) (pose spray2 q-right)
    (on pot table) (pose pot q-spray1)
    (handempty fetch)))
)
