"""Prototype of a scripted expert for robosuite TwoArmTransport (issue 25), in Python.

NOT used by uapa and not finished: it is the exploration a Rust expert in
`core/src/envs/scripted/` will be ported from, committed so its findings survive the session.
Run it with the manipulation venv (`make setup-manip`):

    .deps/venv-manip/bin/python scripts/prototypes/transport_expert.py 0,7,9 700 [v FROM TO]

(seeds, horizon, and `v FROM TO` to print the state every 25 steps and every 3rd in
[FROM, TO)). It drives both arms statelessly from the worker's observation (59 values: the
41 `object` values, then robot0/robot1 eef_pos, eef_quat, gripper_qpos), as the Rust experts do.

State on 2026-12-21 (noiseless, horizon 700):
- robot1 puts the trash into the trash bin by step ~140 on every seed tried (0, 1, 7, 9).
- robot0 lifts the lid off (grasp across the handle: eef yaw = lid yaw + 90°), carries it in
  +x and lets go past x = 0.45: it falls off the table. In -x robot0's own arm blocks it.
- robot0 grasps the hammer next to its head (0.065-0.078 from the handle centre), rises
  until its lowest point clears the walls, then turns it so the head points at itself (-y)
  and presents the handle centre at (0, 0, 1.02). Reached on seeds 0, 7 and 9 in some
  versions; in this (last) version no seed of 0, 1, 7, 9 completes: seed 7 arrives turned
  but tilted 43° head-down (the turn shifts the grasp), seed 0 drops the hammer in the lift,
  seed 9 completes the hand-over at step ~350 (robot1 closed on the tail, robot0 open) and
  the hammer then swings out of robot1's tail grasp within 50 steps: a tail grasp across the
  handle does not survive the swing, whatever robot0 does.
- Why grasps fail: the hammer is light (0.049 kg, centre of mass 0.053 from the handle centre
  towards the head) and MuJoCo's default contacts (condim 3) have no torsional friction, so a
  grasp across the handle is a free pivot about the fingers' axis. Grasped 2 cm short of the
  centre of mass (tail side) it swings head-down to vertical; grasped at the tail it swings
  ~45° and the head hits the bin; grasped next to the head, the head box (3.25 cm against the
  handle's 3 cm) touches the fingers and stops the swing (~9° of tilt). A grasp with the
  fingers closing *along* the handle (on the head's faces) would resist the swing by
  friction, but the head is where robot0's stable grasp is.
- The hand-over is the open problem: robot1 closes on the tail (P - 0.05 u) or near the
  middle (P - 0.01 u) and robot0 opens, but then the hammer swings in robot1's grasp and
  slips out on most seeds. One version (robot1 at P - 0.05 u, robot0 rising while opening)
  completed seed 0 at step 328 and failed seed 9 on the slip. The "held" tests (closed gap,
  distance to the handle segment) flicker while the hammer swings and send an arm back to
  grasping (opening): they need wide thresholds. `transport_handover.py` (same folder) tries
  a side grasp for robot1 instead and completes 2-3 of 10 seeds. After letting go, robot0 must open in place
  and rise: backing off towards -y drags its fingers into the head (on its side of the
  grasp) and pulls the hammer out of robot1's hand. Next to try: a pitched presenting hand
  (issue 25's hint), setting contact condim 4/6 is NOT an option (it changes the task).
Facts measured here: OSC_POSE deltas are in the world frame for both arms (robosuite 1.4.1);
finger closing axis = eef yaw - 90° for both arms; the handle axis is the payload quaternion's
local z (head at +0.116 along it); its direction is within 30° of +y or -y (about half each);
bin walls top out at z = 0.951; the trash cube is 4 cm; the lid is heavy enough that OSC
sags ~3 cm under it; a robosuite step is ~20 ms here, so a 700-step episode is ~15-60 s.
"""
import math, sys, time

import numpy as np
GAIN=10.0; YAW_GAIN=3.0
def p(e): return max(-1.0,min(1.0,GAIN*e))
def turn(e): return max(-1.0,min(1.0,YAW_GAIN*e))
def yaw(q):
    x,y,z,w=q; return math.atan2(2*(w*z+x*y),1-2*(y*y+z*z))
def wrap(a,per): return (a+per/2)%per-per/2
def rot_z_axis(q):
    x,y,z,w=q
    return np.array([2*(x*z+w*y), 2*(y*z-w*x), 1-2*(x*x+y*y)])
def toward(d,grip): return [p(d[0]),p(d[1]),p(d[2]),0,0,0,grip]

CLOSED=0.036   # finger gap below which closed (hammer handle 3cm, trash 4cm, lid handle 2cm)
HOVER=0.06
WALL_CLEAR=1.02
HANDOVER=np.array([0.0,0.0,1.02])  # where the hammer's handle centre is presented
LID_DROP=np.array([0.52,-0.45])

class Transport:
    def __init__(s, start_bin): s.start=np.array(start_bin)
    def act(s,o):
        s.o=o
        P=o[0:3]; Pq=o[3:7]; T=o[7:10]; Tq=o[10:14]; L=o[14:17]; Lq=o[17:21]
        TB=o[21:24]; XB=o[24:27]; p_in=o[39]>0.5; t_in=o[40]>0.5
        e0=o[41:44]; q0=o[44:48]; g0=o[48]-o[49]
        e1=o[50:53]; q1=o[53:57]; g1=o[57]-o[58]
        u=rot_z_axis(Pq); u[2]=0; u/=np.linalg.norm(u)
        # each arm grasps the handle on its own side: next to the head (near the centre of
        # mass) or near the tail end
        G0=P + 0.07*u   # robot0: next to the head, which stops the hammer pivoting
        G1=P - 0.06*u    # robot1: the tail (the hammer swings head-down once robot0 lets go)
        uz=rot_z_axis(Pq)[2]
        low=P[2]-0.13*abs(uz)-0.02
        hyaw=math.atan2(u[1],u[0])
        lid_home=np.hypot(*(L[:2]-s.start[:2]))<0.28 and L[2]>0.95
        held1 = 0.01<g1<CLOSED and seg(e1,P,u)<0.04 and P[2]>0.86
        held0 = 0.01<g0<CLOSED and seg(e0,P,u)<0.05 and P[2]>0.86
        s.low=low; s.u=u
        s.dbg=(held0,held1,round(seg(e0,P,u),3),round(float(np.linalg.norm(e1-G1)),3))
        a0=s.arm0(o,P,G0,hyaw,L,Lq,e0,q0,g0,lid_home,held0,held1,p_in)
        a1=s.arm1(o,P,G1,hyaw,T,Tq,TB,XB,e1,q1,g1,t_in,held0,held1,p_in)
        return np.array(a0+a1)
    def grasp(s,e,q,g,target,tyaw,per,closed_thr=CLOSED,at=0.01,lift=0.0,travel=1.0,zat=0.015):
        # zat: how close in height before closing (the hammer wants 6 mm: handover prototype)
        target=target+np.array([0,0,lift])
        d=target-e; hz=np.hypot(d[0],d[1]); err=wrap(tyaw-yaw(q),per)
        if hz<at and abs(d[2])<zat:
            a=[0,0,0,0,0,0,1.0]; 
            if g<closed_thr: a[2]=1.0
        elif hz<0.008 and abs(err)<0.05: a=toward(d,-1.0)
        elif hz<0.02:
            a=toward([d[0],d[1],d[2]+HOVER],-1.0)
        else:
            a=toward([d[0],d[1],max(target[2]+HOVER,travel)-e[2]],-1.0)
        a[5]=turn(err); return a
    def carry(s,e,obj,goal,grip=1.0,clear=WALL_CLEAR):
        # move obj to goal: rise to clear first, travel, then descend
        d=goal-obj
        if np.hypot(d[0],d[1])>0.02:
            if obj[2]<clear-0.01: return [0.2*p(d[0]),0.2*p(d[1]),p(clear+0.03-obj[2]),0,0,0,grip]
            return [p(d[0]),p(d[1]),p(max(goal[2],clear+0.03)-obj[2]),0,0,0,grip]
        return [p(d[0]),p(d[1]),p(d[2]),0,0,0,grip]
    def lid(s,L,Lq,e0,q0,g0):
        # robot0 lifts the lid off across its handle and drops it off the table in +x
        lid_held = g0<0.03 and np.linalg.norm(L-e0)<0.05 and L[2]>0.985
        if lid_held:
            d=LID_DROP-L[:2]
            if L[0]>LID_DROP[0]-0.07: return [0,0,0,0,0,0,-1.0]
            if L[2]<1.0: return [0,0,1.0,0,0,0,1.0]
            return [p(d[0]),p(d[1]),p(1.08-L[2]),0,0,0,1.0]
        return s.grasp(e0,q0,g0,L,yaw(Lq)+math.pi/2,math.pi,closed_thr=0.03)
    def arm0(s,o,P,G0,hyaw,L,Lq,e0,q0,g0,lid_home,held0,held1,p_in):
        low=s.low
        if lid_home: return s.lid(L,Lq,e0,q0,g0)
        if held1 or p_in:
            # let go and retreat
            # open in place, then straight up: the head is on this side of the grasp, and
            # moving towards -y would drag the fingers into it
            u=s.u
            if g0<0.06 and seg(e0,P,u)<0.05: return [0,0,0,0,0,0,-1.0]
            if e0[2]<1.2: return [0,0,1.0,0,0,0,-1.0]
            goal=np.array([0.0,-0.45,1.15]); return toward(goal-e0,-1.0)
        if held0:
            if low<0.97: return [0,0,0.5,0,0,0,1.0]
            err=wrap(-math.pi/2-hyaw,2*math.pi)
            if abs(err)>0.3:
                # turn the head towards robot0 high up, before travelling
                a=[0,0,p(1.10-P[2]),0,0,0,1.0]
                if low>1.0: a[5]=turn(err)
                return a
            a=s.carry(e0,P,HANDOVER.copy(),1.0)
            a[5]=turn(err)
            return a
        return s.grasp(e0,q0,g0,G0,hyaw,math.pi,lift=0.005)
    def arm1(s,o,P,G1,hyaw,T,Tq,TB,XB,e1,q1,g1,t_in,held0,held1,p_in):
        if not t_in:
            t_held = g1<0.045 and np.linalg.norm(T-e1)<0.03 and T[2]>0.86
            if t_held:
                goal=np.array([XB[0],XB[1],1.0])
                if np.hypot(*(goal[:2]-T[:2]))<0.02: return [0,0,0,0,0,0,-1.0]
                return s.carry(e1,T,goal,1.0)
            return s.grasp(e1,q1,g1,T,yaw(Tq),math.pi/2,closed_thr=0.045,lift=0.005)
        if p_in:
            return [0,0,0.5,0,0,0,-1.0]
        if held1:
            u=s.u; e0=o[41:44]
            if (g0_open(o) and seg(e0,P,u)>0.06) or not held0:
                goal=np.array([TB[0],TB[1],0.93])
                d=goal-P
                lowest=min(P[2]-0.13*abs(uz_of(o)), e1[2]-0.2)
                if np.hypot(d[0],d[1])<0.04:
                    if lowest>0.87: return [p(d[0]),p(d[1]),-0.5,0,0,0,1.0]
                    return [0,0,0,0,0,0,-1.0]
                if lowest<0.99: return [0,0,1.0,0,0,0,1.0]
                return [p(d[0]),p(d[1]),0,0,0,0,1.0]
            return [0,0,0,0,0,0,1.0]
        if held0 and np.linalg.norm(P-HANDOVER)<0.03 and abs(wrap(-math.pi/2-hyaw,2*math.pi))<0.1:
            return s.grasp(e1,q1,g1,G1,hyaw,math.pi)
        goal=HANDOVER+np.array([0,0.25,0.08])
        a=toward(goal-e1,-1.0); a[5]=turn(wrap(math.pi-yaw(q1),math.pi)); return a
def seg(e,P,u):
    t=max(-0.1,min(0.1,float(np.dot(e-P,u))))
    return float(np.linalg.norm(e-(P+t*u)))
def uz_of(o): return rot_z_axis(o[3:7])[2]
def g0_open(o): return (o[48]-o[49])>0.06


def main():
    import os
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..', '..', 'core', 'python'))
    import env_worker as w
    e = w.make("transport", 700); e.spec(); env=e.env
    o=e.reset(0); start=o[14:17].copy()
    seeds=[int(x) for x in sys.argv[1].split(",")]; H=int(sys.argv[2]) if len(sys.argv)>2 else 700
    for sd in seeds:
        o=e.reset(sd); x=Transport(start); t0=time.time(); ok=None
        for k in range(H):
            a=x.act(o); o,r,_,done=e.step(a)
            if len(sys.argv)>3 and (k%25==0 or (int(sys.argv[4])<=k<int(sys.argv[5]) and k%3==0)):
                print(k, "P",np.round(o[0:3],3),"L",np.round(o[14:17],3),"T",np.round(o[7:10],3),"e0",np.round(o[41:44],3),"g0",round(o[48]-o[49],3),"e1",np.round(o[50:53],3),"g1",round(o[57]-o[58],3),"flags",o[39],o[40],"u",np.round(rot_z_axis(o[3:7]),2),"y0",round(yaw(o[44:48]),2), x.dbg if hasattr(x,"dbg") else None)
            if done: ok=k; break
        print("seed",sd,"success at",ok,"time",round(time.time()-t0,1))


if __name__ == '__main__':
    main()
