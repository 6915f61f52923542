"""The rocker-bogie layout (``layout: rocker_bogie``; seed 002, Thianwiboon & Sangveraphunsiri).

Per side a rocker, a passive joint hung from the body, carries a bogie (a passive joint on the
rocker's link) with two wheels, the front and the middle one, and a rear wheel of its own. The
contact-angle estimator solves such a side in closed form (seed 002 eq. (15)-(17),
``rover_control.estimation.contact_angles``). The turning centre lies on the unsteered
(middle) wheels' line, as in the generic layout (seed 002 section 5.2, figure 9).
"""

from dataclasses import replace

from rover_control.vehicles.base import Side, VehicleError, VehicleLayout


class Layout(VehicleLayout):
    """Rocker-bogie sides. Raises VehicleError if a side lacks that structure."""

    name = 'rocker_bogie'

    def sides(self) -> tuple:
        """Per side: its rocker (a passive joint hung from the root), its bogie (the one passive
        joint hung from the rocker's link, carrying exactly two wheels) and its rear wheel (the
        one wheel on the rocker outside the bogie)."""
        model = self.model
        groups: dict = {}
        for k, wheel in enumerate(model.wheels):
            rocker = next((j.name for j in model.chain(wheel.link)
                           if j.kind == 'passive' and j.parent == model.root), None)
            if rocker is None:
                raise VehicleError(f'{model.name}: wheel {wheel.name} hangs from no rocker (a '
                                   f'passive joint on {model.root})')
            groups.setdefault(rocker, []).append(k)
        centres = model.wheel_centres()
        sides = []
        for rocker, members in groups.items():
            members = self._front_to_back(members)
            name = 'left' if centres[members, 1].mean() >= 0 else 'right'
            rocker_link = model.joints[rocker].child
            bogies = [j for j in model.joints.values()
                      if j.kind == 'passive' and j.parent == rocker_link]
            if len(bogies) != 1:
                raise VehicleError(f'{model.name}: rocker {rocker} carries {len(bogies)} bogies '
                                   f'(passive joints), not one')
            bogie = bogies[0]
            on_bogie = [k for k in members
                        if bogie.name in {j.name for j in model.chain(model.wheels[k].link)}]
            rear = [k for k in members if k not in on_bogie]
            if len(on_bogie) != 2 or len(rear) != 1:
                raise VehicleError(f'{model.name}: side {name} has {len(on_bogie)} wheels on '
                                   f'its bogie and {len(rear)} on its rocker, not 2 and 1')
            side = Side(name=name, wheels=members)
            sides.append(replace(side, rocker=rocker, bogie=bogie.name,
                                 bogie_wheels=tuple(on_bogie), rear=rear[0],
                                 pivot_link=bogie.child))
        return self.checked_sides(sides)
